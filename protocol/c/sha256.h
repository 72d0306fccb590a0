/* SHA-256 (FIPS 180-4), incremental, no allocation: the hash behind frame auth and gain digests. */
#ifndef AEROCTL_SHA256_H
#define AEROCTL_SHA256_H

#include <stddef.h>
#include <stdint.h>

#define SHA256_DIGEST_BYTES 32u
#define SHA256_BLOCK_BYTES 64u

/* Running hash state; the caller owns it (stack or struct member). */
typedef struct {
    uint32_t h[8];                    /* chaining value H0..H7 */
    uint64_t total_bytes;             /* message length so far */
    uint8_t block[SHA256_BLOCK_BYTES];/* partial block */
    uint32_t block_len;               /* bytes used in block */
} sha256_state_t;

void sha256_init(sha256_state_t *st);
void sha256_update(sha256_state_t *st, const void *data, size_t len);
/* Writes the digest and leaves st unusable until the next sha256_init. */
void sha256_final(sha256_state_t *st, uint8_t out[SHA256_DIGEST_BYTES]);
/* One-shot convenience. */
void sha256(const void *data, size_t len, uint8_t out[SHA256_DIGEST_BYTES]);

#endif
