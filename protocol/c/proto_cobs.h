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
 * computed in the same pass, both by 32-bit words (proto_cobs_crc_feed); *crc (if not NULL) gets
 * the CRC. Equals proto_cobs_encode over in | le32(proto_crc32c(0, in, n)). Returns the encoded
 * length, or -1 when cap < n + 4 + proto_cobs_overhead(n + 4). In-place use is allowed when
 * in == out + proto_cobs_overhead(n + 4) (the CRC is not read from memory). */
int proto_cobs_encode_crc32c(const uint8_t *in, size_t n, uint8_t *out, size_t cap, uint32_t *crc);

/* proto_cobs_encode_crc32c in pieces: begin, feed the input in any number of pieces (in order,
 * any lengths; pieces of a multiple of 4 bytes keep to the word path), end. The output is the
 * same as one proto_cobs_encode_crc32c call over the concatenated input, in-place use
 * included (the pieces read from out + proto_cobs_overhead(n + 4) onwards, n the whole input).
 * No bounds check: out must hold n + 4 + proto_cobs_overhead(n + 4) bytes. */
typedef struct {
    uint8_t *code_at; /* the open block's code byte */
    uint8_t *w;       /* where the next encoded byte goes */
    uint8_t *out;     /* the encoding's first byte */
    uint32_t crc;     /* the CRC-32C so far, inverted */
} proto_cobs_crc_t;
void proto_cobs_crc_begin(proto_cobs_crc_t *e, uint8_t *out);
void proto_cobs_crc_feed(proto_cobs_crc_t *e, const uint8_t *in, size_t n);
/* Appends the CRC, closes the last block; returns the encoded length, *crc (if not NULL) the CRC. */
size_t proto_cobs_crc_end(proto_cobs_crc_t *e, uint32_t *crc);

#endif
