/* SipHash-2-4 (Aumasson & Bernstein, "SipHash: a fast short-input PRF", 2012): a 64-bit MAC
 * under a 128-bit key, the downlink tag (protocol/framing.md, "Downlink authentication").
 * Incremental by 8-byte words so a caller can spread one message over several calls. */
#ifndef AEROCTL_SIPHASH_H
#define AEROCTL_SIPHASH_H

#include <stddef.h>
#include <stdint.h>

#define SIPHASH_KEY_BYTES 16u
#define SIPHASH_TAG_BYTES 8u

typedef struct {
    uint64_t v0, v1, v2, v3;
} siphash_state_t;

void siphash_init(siphash_state_t *st, const uint8_t key[SIPHASH_KEY_BYTES]);
/* Absorb n_words whole 8-byte little-endian words from data (two compression rounds each). */
void siphash_words(siphash_state_t *st, const uint8_t *data, size_t n_words);
/* The last (len mod 8) bytes of a message of len bytes, the length byte, four finalisation
 * rounds; returns the tag (written as 8 bytes little-endian by the callers). */
uint64_t siphash_final(siphash_state_t *st, const uint8_t *tail, size_t len);
/* One call: the tag of data[0..len). */
uint64_t siphash24(const uint8_t key[SIPHASH_KEY_BYTES], const uint8_t *data, size_t len);

#endif
