/* CRC-32C (Castagnoli) for frame integrity; see protocol/framing.md for why this CRC. */
#ifndef AEROCTL_PROTO_CRC_H
#define AEROCTL_PROTO_CRC_H

#include <stddef.h>
#include <stdint.h>

/* CRC-32C (reflected poly 0x82F63B78, init and xorout 0xFFFFFFFF; check value of "123456789"
 * is 0xE3069283). Chainable like zlib's crc32: start with crc = 0 and pass the previous
 * result to continue over more bytes. */
uint32_t proto_crc32c(uint32_t crc, const uint8_t *data, size_t len);

/* The reflected CRC of each byte value (const, in flash on the target): one step is
 * crc = (crc >> 8) ^ proto_crc32c_table[(crc ^ byte) & 0xff] on the inverted CRC. The frame
 * encoder (proto_cobs_encode_crc32c) runs it in its COBS pass. */
extern const uint32_t proto_crc32c_table[256];

#endif
