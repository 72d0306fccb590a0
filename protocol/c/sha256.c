/* SHA-256 per FIPS 180-4 section 6.2, written for the firmware core: portable C11, byte-wise
 * big-endian loads so it is independent of host endianness, no tables beyond the constants. */
#include "sha256.h"

#include <string.h>

/* FIPS 180-4 4.2.2: first 32 bits of the fractional parts of the cube roots of the first 64
 * primes. */
static const uint32_t k_round[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
    0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
    0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
    0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
    0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u,
};

static uint32_t rotr32(uint32_t x, unsigned n) { return (x >> n) | (x << (32u - n)); }

/* FIPS 180-4 4.1.2 functions; the rotations fold into the M4's shifted operands. */
#define BSIG0(x)     (rotr32((x), 2) ^ rotr32((x), 13) ^ rotr32((x), 22))
#define BSIG1(x)     (rotr32((x), 6) ^ rotr32((x), 11) ^ rotr32((x), 25))
#define SSIG0(x)     (rotr32((x), 7) ^ rotr32((x), 18) ^ ((x) >> 3))
#define SSIG1(x)     (rotr32((x), 17) ^ rotr32((x), 19) ^ ((x) >> 10))
#define CH(x, y, z)  ((z) ^ ((x) & ((y) ^ (z))))
#define MAJ(x, y, z) (((x) & (y)) | ((z) & ((x) | (y))))

/* One round t with the working variables named in rotated order: instead of shifting
 * a..h each round, the next round names them one place on. */
#define ROUND(a, b, c, d, e, f, g, h, t)                                                                               \
    do {                                                                                                               \
        uint32_t t1_ = (h) + BSIG1(e) + CH((e), (f), (g)) + K(t) + W(t);                                               \
        (d) += t1_;                                                                                                    \
        (h) = t1_ + BSIG0(a) + MAJ((a), (b), (c));                                                                     \
    } while (0)

/* One compression of a 64-byte block into h (FIPS 180-4 6.2.2), the message schedule kept
 * as a 16-word ring: w[t mod 16] becomes W_t when round t needs it. */
static void sha256_compress(uint32_t h[8], const uint8_t *p)
{
    uint32_t w[16];
    for (unsigned t = 0; t < 16; ++t) {
        w[t] = ((uint32_t)p[4 * t] << 24) | ((uint32_t)p[4 * t + 1] << 16) | ((uint32_t)p[4 * t + 2] << 8) |
            (uint32_t)p[4 * t + 3];
    }
    uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], hh = h[7];
    /* 16 rounds per pass, so every ring index is a constant. Rounds 16..63 first turn
     * w[t mod 16] into W_t = s1(W_t-2) + W_t-7 + s0(W_t-15) + W_t-16, in place. */
#define W(t)                                                                                                           \
    (s_ == 0u ? w[(t)&15u] : (w[(t)&15u] += SSIG1(w[((t)-2u) & 15u]) + w[((t)-7u) & 15u] + SSIG0(w[((t)-15u) & 15u])))
    for (unsigned s_ = 0; s_ < 4u; ++s_) {
        const uint32_t *k_ = k_round + 16u * s_;
#define K(t) k_[(t)]
        ROUND(a, b, c, d, e, f, g, hh, 0u);
        ROUND(hh, a, b, c, d, e, f, g, 1u);
        ROUND(g, hh, a, b, c, d, e, f, 2u);
        ROUND(f, g, hh, a, b, c, d, e, 3u);
        ROUND(e, f, g, hh, a, b, c, d, 4u);
        ROUND(d, e, f, g, hh, a, b, c, 5u);
        ROUND(c, d, e, f, g, hh, a, b, 6u);
        ROUND(b, c, d, e, f, g, hh, a, 7u);
        ROUND(a, b, c, d, e, f, g, hh, 8u);
        ROUND(hh, a, b, c, d, e, f, g, 9u);
        ROUND(g, hh, a, b, c, d, e, f, 10u);
        ROUND(f, g, hh, a, b, c, d, e, 11u);
        ROUND(e, f, g, hh, a, b, c, d, 12u);
        ROUND(d, e, f, g, hh, a, b, c, 13u);
        ROUND(c, d, e, f, g, hh, a, b, 14u);
        ROUND(b, c, d, e, f, g, hh, a, 15u);
#undef K
    }
#undef W
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += hh;
}

void sha256_rounds_begin(sha256_rounds_t *r, const uint32_t h[8], const uint8_t block[SHA256_BLOCK_BYTES])
{
    for (unsigned t = 0; t < 16; ++t) {
        r->w[t] = ((uint32_t)block[4 * t] << 24) | ((uint32_t)block[4 * t + 1] << 16) |
            ((uint32_t)block[4 * t + 2] << 8) | (uint32_t)block[4 * t + 3];
    }
    memcpy(r->v, h, sizeof r->v);
    r->t = 0;
}

/* Eight rounds t0..t0+7 on v, t0 a multiple of 8; one function per (t0 & 8, t0 >= 16), so
 * every ring index is a constant in each. */
#define EIGHT_ROUNDS(name)                                                                                             \
    static void name(uint32_t v[8], uint32_t w[16], const uint32_t *k)                                                 \
    {                                                                                                                  \
        uint32_t a = v[0], b = v[1], c = v[2], d = v[3], e = v[4], f = v[5], g = v[6], hh = v[7];                      \
        ROUND(a, b, c, d, e, f, g, hh, 0u);                                                                            \
        ROUND(hh, a, b, c, d, e, f, g, 1u);                                                                            \
        ROUND(g, hh, a, b, c, d, e, f, 2u);                                                                            \
        ROUND(f, g, hh, a, b, c, d, e, 3u);                                                                            \
        ROUND(e, f, g, hh, a, b, c, d, 4u);                                                                            \
        ROUND(d, e, f, g, hh, a, b, c, 5u);                                                                            \
        ROUND(c, d, e, f, g, hh, a, b, 6u);                                                                            \
        ROUND(b, c, d, e, f, g, hh, a, 7u);                                                                            \
        v[0] = a;                                                                                                      \
        v[1] = b;                                                                                                      \
        v[2] = c;                                                                                                      \
        v[3] = d;                                                                                                      \
        v[4] = e;                                                                                                      \
        v[5] = f;                                                                                                      \
        v[6] = g;                                                                                                      \
        v[7] = hh;                                                                                                     \
    }
#define K(t) k[(t)]
#define W(t)                                                                                                           \
    (!SCHED ? w[(HALF + (t)) & 15u]                                                                                    \
            : (w[(HALF + (t)) & 15u] +=                                                                                \
               SSIG1(w[(HALF + (t)-2u) & 15u]) + w[(HALF + (t)-7u) & 15u] + SSIG0(w[(HALF + (t)-15u) & 15u])))
#define HALF  0u
#define SCHED 0
EIGHT_ROUNDS(rounds_0_7)
#undef HALF
#undef SCHED
#define HALF  8u
#define SCHED 0
EIGHT_ROUNDS(rounds_8_15)
#undef HALF
#undef SCHED
#define HALF  0u
#define SCHED 1
EIGHT_ROUNDS(rounds_even_sched)
#undef HALF
#undef SCHED
#define HALF  8u
#define SCHED 1
EIGHT_ROUNDS(rounds_odd_sched)
#undef HALF
#undef SCHED
#undef W
#undef K

unsigned sha256_rounds_run(sha256_rounds_t *r, unsigned n)
{
    unsigned done = 0;
    /* in steps of 8 rounds; a budget that is not a multiple of 8 still gets its last step */
    while (r->t < 64u && done < n) {
        const uint32_t *k = k_round + r->t;
        switch (r->t) {
        case 0: rounds_0_7(r->v, r->w, k); break;
        case 8: rounds_8_15(r->v, r->w, k); break;
        case 16:
        case 32:
        case 48: rounds_even_sched(r->v, r->w, k); break;
        default: rounds_odd_sched(r->v, r->w, k); break;
        }
        r->t = (uint8_t)(r->t + 8u);
        done += 8u;
    }
    return done;
}

void sha256_rounds_end(const sha256_rounds_t *r, uint32_t h[8])
{
    for (unsigned i = 0; i < 8; ++i) h[i] += r->v[i];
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
