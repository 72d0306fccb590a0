/* SHA-256 per FIPS 180-4 section 6.2, written for the firmware core: portable C11, byte-wise
 * big-endian loads so it is independent of host endianness, no tables beyond the constants. */
#include "sha256.h"

#include <string.h>

/* FIPS 180-4 4.2.2: first 32 bits of the fractional parts of the cube roots of the first 64
 * primes. */
static const uint32_t k_round[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u,
    0xab1c5ed5u, 0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu,
    0x9bdc06a7u, 0xc19bf174u, 0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu,
    0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau, 0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u,
    0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u, 0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu,
    0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u, 0xa2bfe8a1u, 0xa81a664bu,
    0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u, 0x19a4c116u,
    0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u,
    0xc67178f2u,
};

static uint32_t rotr32(uint32_t x, unsigned n) { return (x >> n) | (x << (32u - n)); }

/* One compression of a 64-byte block into st->h (FIPS 180-4 6.2.2). */
static void sha256_compress(uint32_t h[8], const uint8_t *p)
{
    uint32_t w[64];
    for (unsigned t = 0; t < 16; ++t) {
        w[t] = ((uint32_t)p[4 * t] << 24) | ((uint32_t)p[4 * t + 1] << 16) |
               ((uint32_t)p[4 * t + 2] << 8) | (uint32_t)p[4 * t + 3];
    }
    for (unsigned t = 16; t < 64; ++t) {
        uint32_t s0 = rotr32(w[t - 15], 7) ^ rotr32(w[t - 15], 18) ^ (w[t - 15] >> 3);
        uint32_t s1 = rotr32(w[t - 2], 17) ^ rotr32(w[t - 2], 19) ^ (w[t - 2] >> 10);
        w[t] = w[t - 16] + s0 + w[t - 7] + s1;
    }
    uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], hh = h[7];
    for (unsigned t = 0; t < 64; ++t) {
        uint32_t S1 = rotr32(e, 6) ^ rotr32(e, 11) ^ rotr32(e, 25);
        uint32_t ch = (e & f) ^ (~e & g);
        uint32_t t1 = hh + S1 + ch + k_round[t] + w[t];
        uint32_t S0 = rotr32(a, 2) ^ rotr32(a, 13) ^ rotr32(a, 22);
        uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
        uint32_t t2 = S0 + maj;
        hh = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += hh;
}

void sha256_init(sha256_state_t *st)
{
    /* FIPS 180-4 5.3.3 initial hash value. */
    static const uint32_t h0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    memcpy(st->h, h0, sizeof h0);
    st->total_bytes = 0;
    st->block_len = 0;
    memset(st->block, 0, sizeof st->block);
}

void sha256_update(sha256_state_t *st, const void *data, size_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    st->total_bytes += len;
    if (st->block_len > 0) {
        size_t take = SHA256_BLOCK_BYTES - st->block_len;
        if (take > len) take = len;
        memcpy(st->block + st->block_len, p, take);
        st->block_len += (uint32_t)take;
        p += take;
        len -= take;
        if (st->block_len < SHA256_BLOCK_BYTES) return;
        sha256_compress(st->h, st->block);
        st->block_len = 0;
    }
    while (len >= SHA256_BLOCK_BYTES) {
        sha256_compress(st->h, p);
        p += SHA256_BLOCK_BYTES;
        len -= SHA256_BLOCK_BYTES;
    }
    if (len > 0) {
        memcpy(st->block, p, len);
        st->block_len = (uint32_t)len;
    }
}

void sha256_final(sha256_state_t *st, uint8_t out[SHA256_DIGEST_BYTES])
{
    /* FIPS 180-4 5.1.1 padding: 0x80, zeros, 64-bit big-endian bit length. */
    uint64_t bits = st->total_bytes * 8u;
    st->block[st->block_len++] = 0x80u;
    if (st->block_len > SHA256_BLOCK_BYTES - 8u) {
        memset(st->block + st->block_len, 0, SHA256_BLOCK_BYTES - st->block_len);
        sha256_compress(st->h, st->block);
        st->block_len = 0;
    }
    memset(st->block + st->block_len, 0, SHA256_BLOCK_BYTES - 8u - st->block_len);
    for (unsigned i = 0; i < 8; ++i) {
        st->block[SHA256_BLOCK_BYTES - 1u - i] = (uint8_t)(bits >> (8u * i));
    }
    sha256_compress(st->h, st->block);
    for (unsigned i = 0; i < 8; ++i) {
        out[4 * i] = (uint8_t)(st->h[i] >> 24);
        out[4 * i + 1] = (uint8_t)(st->h[i] >> 16);
        out[4 * i + 2] = (uint8_t)(st->h[i] >> 8);
        out[4 * i + 3] = (uint8_t)st->h[i];
    }
    memset(st, 0, sizeof *st);
}

void sha256(const void *data, size_t len, uint8_t out[SHA256_DIGEST_BYTES])
{
    sha256_state_t st;
    sha256_init(&st);
    sha256_update(&st, data, len);
    sha256_final(&st, out);
}
