/* CRC-32C (Castagnoli) for frame integrity; see protocol/framing.md for why this CRC. */
#ifndef AEROCTL_PROTO_CRC_H
#define AEROCTL_PROTO_CRC_H

#include <stddef.h>
#include <stdint.h>

/* CRC-32C (reflected poly 0x82F63B78, init and xorout 0xFFFFFFFF; check value of "123456789"
 * is 0xE3069283). Chainable like zlib's crc32: start with crc = 0 and pass the previous
 * result to continue over more bytes. */
uint32_t proto_crc32c(uint32_t crc, const uint8_t *data, size_t len);

/* Slicing-by-4 tables (const, in flash on the target): table0[b] is the reflected CRC of byte
 * value b, tablek[b] that of b followed by k zero bytes. The steps below run on the inverted
 * CRC; the frame encoder (proto_cobs_encode_crc32c) runs them in its COBS pass. */
extern const uint32_t proto_crc32c_table0[256], proto_crc32c_table1[256], proto_crc32c_table2[256],
    proto_crc32c_table3[256];

/* The 4 bytes at p as a little-endian word (one load on a little-endian target that allows
 * unaligned loads, e.g. the Cortex-M4; any alignment, any host byte order). */
static inline uint32_t proto_load_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* One byte into the inverted CRC. */
static inline uint32_t proto_crc32c_byte(uint32_t crc, uint32_t byte)
{
    return (crc >> 8) ^ proto_crc32c_table0[(crc ^ byte) & 0xffu];
}

/* Four bytes, as proto_load_le32 reads them, into the inverted CRC. */
static inline uint32_t proto_crc32c_word(uint32_t crc, uint32_t le_word)
{
    const uint32_t c = crc ^ le_word;
    return proto_crc32c_table3[c & 0xffu] ^ proto_crc32c_table2[(c >> 8) & 0xffu] ^
        proto_crc32c_table1[(c >> 16) & 0xffu] ^ proto_crc32c_table0[c >> 24];
}

#endif
