/* HMAC-SHA256 (RFC 2104 / FIPS 198-1), incremental, no allocation: the frame auth tag. */
#ifndef AEROCTL_HMAC_SHA256_H
#define AEROCTL_HMAC_SHA256_H

#include <stddef.h>
#include <stdint.h>

#include "sha256.h"

#define HMAC_SHA256_TAG_BYTES SHA256_DIGEST_BYTES

typedef struct {
    sha256_state_t inner;             /* H((K ^ ipad) || message ...) */
    uint8_t okey[SHA256_BLOCK_BYTES]; /* K ^ opad, kept for the outer hash */
} hmac_sha256_state_t;

/* Keys longer than one block are hashed first (RFC 2104 section 2). */
void hmac_sha256_init(hmac_sha256_state_t *st, const uint8_t *key, size_t key_len);
void hmac_sha256_update(hmac_sha256_state_t *st, const void *data, size_t len);
void hmac_sha256_final(hmac_sha256_state_t *st, uint8_t out[HMAC_SHA256_TAG_BYTES]);
void hmac_sha256(const uint8_t *key, size_t key_len, const void *data, size_t len, uint8_t out[HMAC_SHA256_TAG_BYTES]);

/* The key's two padded blocks compressed once (RFC 2104 section 4): with it a MAC costs the
 * message's blocks plus one compression, not plus three. Holds key-equivalent secrets. */
typedef struct {
    uint32_t inner[8]; /* SHA-256 chaining value after the block K ^ ipad */
    uint32_t outer[8]; /* after K ^ opad */
} hmac_sha256_pre_t;

void hmac_sha256_precompute(hmac_sha256_pre_t *pre, const uint8_t *key, size_t key_len);
/* Equals hmac_sha256() with the key `pre` was computed from. */
void hmac_sha256_pre(const hmac_sha256_pre_t *pre, const void *data, size_t len, uint8_t out[HMAC_SHA256_TAG_BYTES]);

#endif
