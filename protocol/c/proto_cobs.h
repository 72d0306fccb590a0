/* COBS (Cheshire & Baker 1999) block encoding for the serial framing; the decoder is the
 * streaming one in proto_frame.c. */
#ifndef AEROCTL_PROTO_COBS_H
#define AEROCTL_PROTO_COBS_H

#include <stddef.h>
#include <stdint.h>

/* Upper bound of the code bytes this encoder adds to n input bytes: max(1, ceil(n / 254)).
 * The encoded length is at most n + proto_cobs_overhead(n) (minimal COBS: a run of 254
 * non-zero bytes at the end of the input is not followed by an empty block). */
size_t proto_cobs_overhead(size_t n);

/* Encodes in[0..n) into out (no delimiter). Returns the encoded length, or -1 when cap is too
 * small. In-place use is allowed when in == out + proto_cobs_overhead(n) (the write position
 * never passes the read position); any other overlap is undefined. */
int proto_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap);

/* The same encoding of in[0..n) followed by the 4 bytes of its CRC-32C (little endian), the CRC
 * computed in the same pass (one load a byte for both); *crc (if not NULL) gets the CRC.
 * Equals proto_cobs_encode over in | le32(proto_crc32c(0, in, n)). Returns the encoded length,
 * or -1 when cap < n + 4 + proto_cobs_overhead(n + 4). In-place use is allowed when in == out +
 * proto_cobs_overhead(n + 4) (the CRC is not read from memory). */
int proto_cobs_encode_crc32c(const uint8_t *in, size_t n, uint8_t *out, size_t cap, uint32_t *crc);

#endif
