/* SHA-256 (FIPS 180-4), incremental, no allocation: the hash behind frame auth and gain digests. */
#ifndef AEROCTL_SHA256_H
#define AEROCTL_SHA256_H

#include <stddef.h>
#include <stdint.h>

#define SHA256_DIGEST_BYTES 32u
#define SHA256_BLOCK_BYTES  64u

/* Running hash state; the caller owns it (stack or struct member). */
typedef struct {
    uint32_t h[8];                     /* chaining value H0..H7 */
    uint64_t total_bytes;              /* message length so far */
    uint8_t block[SHA256_BLOCK_BYTES]; /* partial block */
    uint32_t block_len;                /* bytes used in block */
} sha256_state_t;

void sha256_init(sha256_state_t *st);
void sha256_update(sha256_state_t *st, const void *data, size_t len);
/* Writes the digest and leaves st unusable until the next sha256_init. */
void sha256_final(sha256_state_t *st, uint8_t out[SHA256_DIGEST_BYTES]);
/* One-shot convenience. */
void sha256(const void *data, size_t len, uint8_t out[SHA256_DIGEST_BYTES]);

/* One compression in slices of rounds, for callers with a work budget per call: begin with a
 * chaining value and a block, run rounds (64 in all) in as many calls as wanted, then add
 * the result into the chaining value. Same result as the whole compression. */
typedef struct {
    uint32_t v[8];  /* working variables a..h */
    uint32_t w[16]; /* message schedule ring: w[t mod 16] is W_t once round t ran */
    uint8_t t;      /* next round, 0..64 */
} sha256_rounds_t;

void sha256_rounds_begin(sha256_rounds_t *r, const uint32_t h[8], const uint8_t block[SHA256_BLOCK_BYTES]);
/* Runs rounds in steps of 8 until at least n ran or all 64 have; returns how many ran (a
 * multiple of 8, so up to n + 7; 0 once all 64 have). */
unsigned sha256_rounds_run(sha256_rounds_t *r, unsigned n);
/* After the 64th round: h[i] += a..h. */
void sha256_rounds_end(const sha256_rounds_t *r, uint32_t h[8]);

#endif
