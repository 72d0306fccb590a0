/* SipHash-2-4 as the paper describes it: four 64-bit words initialised from the key and the
 * constants "somepseudorandomlygeneratedbytes", c = 2 SipRounds per message word, the length
 * in the top byte of the last word, 0xff into v2 and d = 4 SipRounds to finish. */
#include "siphash.h"

static uint64_t rotl(uint64_t x, unsigned b) { return (x << b) | (x >> (64u - b)); }

static uint64_t load_le64(const uint8_t *p)
{
    uint64_t v = 0;
    for (unsigned i = 0; i < 8u; ++i) v |= (uint64_t)p[i] << (8u * i);
    return v;
}

static void sipround(siphash_state_t *s)
{
    s->v0 += s->v1;
    s->v2 += s->v3;
    s->v1 = rotl(s->v1, 13);
    s->v3 = rotl(s->v3, 16);
    s->v1 ^= s->v0;
    s->v3 ^= s->v2;
    s->v0 = rotl(s->v0, 32);
    s->v2 += s->v1;
    s->v0 += s->v3;
    s->v1 = rotl(s->v1, 17);
    s->v3 = rotl(s->v3, 21);
    s->v1 ^= s->v2;
    s->v3 ^= s->v0;
    s->v2 = rotl(s->v2, 32);
}

static void absorb(siphash_state_t *s, uint64_t m)
{
    s->v3 ^= m;
    sipround(s);
    sipround(s);
    s->v0 ^= m;
}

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
    for (size_t i = 0; i < n_words; ++i) absorb(st, load_le64(data + 8u * i));
}

uint64_t siphash_final(siphash_state_t *st, const uint8_t *tail, size_t len)
{
    uint64_t b = (uint64_t)(len & 0xffu) << 56;
    for (size_t i = 0; i < (len & 7u); ++i) b |= (uint64_t)tail[i] << (8u * i);
    absorb(st, b);
    st->v2 ^= 0xffu;
    for (unsigned i = 0; i < 4u; ++i) sipround(st);
    return st->v0 ^ st->v1 ^ st->v2 ^ st->v3;
}

uint64_t siphash24(const uint8_t key[SIPHASH_KEY_BYTES], const uint8_t *data, size_t len)
{
    siphash_state_t st;
    siphash_init(&st, key);
    siphash_words(&st, data, len / 8u);
    return siphash_final(&st, data + (len & ~(size_t)7u), len);
}
