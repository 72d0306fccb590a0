/* SipHash-2-4 as the paper describes it: four 64-bit words initialised from the key and the
 * constants "somepseudorandomlygeneratedbytes", c = 2 SipRounds per message word, the length
 * in the top byte of the last word, 0xff into v2 and d = 4 SipRounds to finish. */
#include "siphash.h"

static uint64_t rotl(uint64_t x, unsigned b) { return (x << b) | (x >> (64u - b)); }

static uint64_t load_le64(const uint8_t *p)
{
    uint32_t lo = (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
    uint32_t hi = (uint32_t)p[4] | ((uint32_t)p[5] << 8) | ((uint32_t)p[6] << 16) | ((uint32_t)p[7] << 24);
    return (uint64_t)lo | ((uint64_t)hi << 32);
}

/* One SipRound on the four words held in locals (a pointer per access costs the M4 a load and
 * a store of each 64-bit word per step). */
#define SIPROUND(v0, v1, v2, v3)                                                                                       \
    do {                                                                                                               \
        v0 += v1;                                                                                                      \
        v2 += v3;                                                                                                      \
        v1 = rotl(v1, 13);                                                                                             \
        v3 = rotl(v3, 16);                                                                                             \
        v1 ^= v0;                                                                                                      \
        v3 ^= v2;                                                                                                      \
        v0 = rotl(v0, 32);                                                                                             \
        v2 += v1;                                                                                                      \
        v0 += v3;                                                                                                      \
        v1 = rotl(v1, 17);                                                                                             \
        v3 = rotl(v3, 21);                                                                                             \
        v1 ^= v2;                                                                                                      \
        v3 ^= v0;                                                                                                      \
        v2 = rotl(v2, 32);                                                                                             \
    } while (0)

void siphash_init(siphash_state_t *st, const uint8_t key[SIPHASH_KEY_BYTES])
{
    uint64_t k0 = load_le64(key), k1 = load_le64(key + 8);
    st->v0 = k0 ^ 0x736f6d6570736575ull;
    st->v1 = k1 ^ 0x646f72616e646f6dull;
    st->v2 = k0 ^ 0x6c7967656e657261ull;
    st->v3 = k1 ^ 0x7465646279746573ull;
}

void siphash_words(siphash_state_t *st, const uint8_t *data, size_t n_words)
{
    uint64_t v0 = st->v0, v1 = st->v1, v2 = st->v2, v3 = st->v3;
    for (size_t i = 0; i < n_words; ++i) {
        uint64_t m = load_le64(data + 8u * i);
        v3 ^= m;
        SIPROUND(v0, v1, v2, v3);
        SIPROUND(v0, v1, v2, v3);
        v0 ^= m;
    }
    st->v0 = v0;
    st->v1 = v1;
    st->v2 = v2;
    st->v3 = v3;
}

uint64_t siphash_final(siphash_state_t *st, const uint8_t *tail, size_t len)
{
    uint8_t last[8] = {0};
    for (size_t i = 0; i < (len & 7u); ++i) last[i] = tail[i];
    last[7] = (uint8_t)(len & 0xffu);
    siphash_words(st, last, 1);
    uint64_t v0 = st->v0, v1 = st->v1, v2 = st->v2 ^ 0xffu, v3 = st->v3;
    for (unsigned i = 0; i < 4u; ++i) SIPROUND(v0, v1, v2, v3);
    return v0 ^ v1 ^ v2 ^ v3;
}

uint64_t siphash24(const uint8_t key[SIPHASH_KEY_BYTES], const uint8_t *data, size_t len)
{
    siphash_state_t st;
    siphash_init(&st, key);
    siphash_words(&st, data, len / 8u);
    return siphash_final(&st, data + (len & ~(size_t)7u), len);
}
