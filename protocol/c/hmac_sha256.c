/* HMAC-SHA256 per RFC 2104: H((K ^ opad) || H((K ^ ipad) || m)), K zero-padded to 64 bytes. */
#include "hmac_sha256.h"

#include <string.h>

void hmac_sha256_init(hmac_sha256_state_t *st, const uint8_t *key, size_t key_len)
{
    uint8_t k0[SHA256_BLOCK_BYTES];
    uint8_t ikey[SHA256_BLOCK_BYTES];
    memset(k0, 0, sizeof k0);
    if (key_len > SHA256_BLOCK_BYTES) {
        sha256(key, key_len, k0);
    } else if (key_len > 0) {
        memcpy(k0, key, key_len);
    }
    for (unsigned i = 0; i < SHA256_BLOCK_BYTES; ++i) {
        ikey[i] = (uint8_t)(k0[i] ^ 0x36u);
        st->okey[i] = (uint8_t)(k0[i] ^ 0x5cu);
    }
    sha256_init(&st->inner);
    sha256_update(&st->inner, ikey, sizeof ikey);
    memset(k0, 0, sizeof k0);
    memset(ikey, 0, sizeof ikey);
}

void hmac_sha256_update(hmac_sha256_state_t *st, const void *data, size_t len) { sha256_update(&st->inner, data, len); }

void hmac_sha256_final(hmac_sha256_state_t *st, uint8_t out[HMAC_SHA256_TAG_BYTES])
{
    uint8_t inner_digest[SHA256_DIGEST_BYTES];
    sha256_state_t outer;
    sha256_final(&st->inner, inner_digest);
    sha256_init(&outer);
    sha256_update(&outer, st->okey, sizeof st->okey);
    sha256_update(&outer, inner_digest, sizeof inner_digest);
    sha256_final(&outer, out);
    memset(inner_digest, 0, sizeof inner_digest);
    memset(st, 0, sizeof *st);
}

void hmac_sha256(const uint8_t *key, size_t key_len, const void *data, size_t len, uint8_t out[HMAC_SHA256_TAG_BYTES])
{
    hmac_sha256_state_t st;
    hmac_sha256_init(&st, key, key_len);
    hmac_sha256_update(&st, data, len);
    hmac_sha256_final(&st, out);
}

void hmac_sha256_precompute(hmac_sha256_pre_t *pre, const uint8_t *key, size_t key_len)
{
    hmac_sha256_state_t st;
    hmac_sha256_init(&st, key, key_len);
    memcpy(pre->inner, st.inner.h, sizeof pre->inner);
    sha256_state_t outer;
    sha256_init(&outer);
    sha256_update(&outer, st.okey, sizeof st.okey);
    memcpy(pre->outer, outer.h, sizeof pre->outer);
    memset(&st, 0, sizeof st);
    memset(&outer, 0, sizeof outer);
}

/* A SHA-256 state that has absorbed exactly one block whose chaining value is h. */
static void resume_after_block(sha256_state_t *st, const uint32_t h[8])
{
    sha256_init(st);
    memcpy(st->h, h, sizeof st->h);
    st->total_bytes = SHA256_BLOCK_BYTES;
}

void hmac_sha256_pre(const hmac_sha256_pre_t *pre, const void *data, size_t len, uint8_t out[HMAC_SHA256_TAG_BYTES])
{
    sha256_state_t st;
    uint8_t inner_digest[SHA256_DIGEST_BYTES];
    resume_after_block(&st, pre->inner);
    sha256_update(&st, data, len);
    sha256_final(&st, inner_digest);
    resume_after_block(&st, pre->outer);
    sha256_update(&st, inner_digest, sizeof inner_digest);
    sha256_final(&st, out);
    memset(inner_digest, 0, sizeof inner_digest);
}
