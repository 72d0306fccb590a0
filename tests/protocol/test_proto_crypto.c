/* SHA-256 against FIPS 180-4 example vectors, HMAC-SHA256 against RFC 4231 test cases, SipHash-2-4 against the published vectors. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <string.h>

#include "hmac_sha256.h"
#include "sha256.h"
#include "siphash.h"

static void hex(const uint8_t *p, size_t n, char *out)
{
    for (size_t i = 0; i < n; ++i) sprintf(out + 2 * i, "%02x", p[i]);
}

static void check_sha(const void *msg, size_t len, const char *want)
{
    uint8_t d[32];
    char s[65];
    sha256(msg, len, d);
    hex(d, 32, s);
    assert_string_equal(s, want);
}

static void test_sha256_fips_180_4_vectors(void **state)
{
    (void)state;
    check_sha("abc", 3, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    check_sha("", 0, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    const char *m448 = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
    check_sha(m448, strlen(m448), "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    const char *m896 = "abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmno"
                       "ijklmnopjklmnopqklmnopqrlmnopqrsmnopqrstnopqrstu";
    check_sha(m896, strlen(m896), "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
}

static void test_sha256_million_a_in_odd_chunks(void **state)
{
    (void)state;
    uint8_t buf[997];
    memset(buf, 'a', sizeof buf);
    sha256_state_t st;
    sha256_init(&st);
    size_t left = 1000000;
    while (left > 0) {
        size_t k = left < sizeof buf ? left : sizeof buf;
        sha256_update(&st, buf, k);
        left -= k;
    }
    uint8_t d[32];
    char s[65];
    sha256_final(&st, d);
    hex(d, 32, s);
    assert_string_equal(s, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

static void test_sha256_split_anywhere_equals_one_shot(void **state)
{
    (void)state;
    uint8_t msg[200];
    for (unsigned i = 0; i < sizeof msg; ++i) msg[i] = (uint8_t)(i * 7u + 3u);
    for (size_t len = 0; len <= sizeof msg; len += 13) {
        uint8_t want[32];
        sha256(msg, len, want);
        for (size_t cut = 0; cut <= len; ++cut) {
            sha256_state_t st;
            uint8_t got[32];
            sha256_init(&st);
            sha256_update(&st, msg, cut);
            sha256_update(&st, msg + cut, len - cut);
            sha256_final(&st, got);
            assert_memory_equal(got, want, 32);
        }
    }
}

/* sha256_rounds_*: "abc" (one padded block) in slices of any size is FIPS 180-4's digest. */
static void test_sha256_rounds_in_slices_equal_the_compression(void **state)
{
    (void)state;
    uint8_t blk[64] = {'a', 'b', 'c', 0x80};
    blk[63] = 24; /* bit length */
    const unsigned slices[] = {1, 3, 8, 13, 64, 1000};
    for (size_t k = 0; k < sizeof slices / sizeof slices[0]; ++k) {
        sha256_state_t st;
        sha256_init(&st);
        sha256_rounds_t r;
        sha256_rounds_begin(&r, st.h, blk);
        unsigned total = 0, ran;
        while ((ran = sha256_rounds_run(&r, slices[k])) != 0) {
            assert_true(ran >= slices[k] || r.t == 64);
            assert_true(ran < slices[k] + 8u);
            total += ran;
        }
        assert_int_equal(total, 64);
        sha256_rounds_end(&r, st.h);
        uint8_t d[32];
        char hx[65];
        for (unsigned i = 0; i < 8; ++i)
            for (unsigned b = 0; b < 4; ++b) d[4 * i + b] = (uint8_t)(st.h[i] >> (24u - 8u * b));
        hex(d, 32, hx);
        assert_string_equal(hx, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}

static void check_hmac(const uint8_t *key, size_t klen, const void *msg, size_t mlen, const char *want)
{
    uint8_t d[32];
    char s[65];
    hmac_sha256(key, klen, msg, mlen, d);
    hex(d, 32, s);
    assert_memory_equal(s, want, strlen(want)); /* case 5 compares the truncated tag */
    /* the same from the key's precomputed blocks */
    hmac_sha256_pre_t pre;
    hmac_sha256_precompute(&pre, key, klen);
    memset(d, 0, sizeof d);
    hmac_sha256_pre(&pre, msg, mlen, d);
    hex(d, 32, s);
    assert_memory_equal(s, want, strlen(want));
}

/* Precomputed blocks equal the plain HMAC for every message length across block edges. */
static void test_hmac_precomputed_equals_plain_for_every_length(void **state)
{
    (void)state;
    const uint8_t key[32] = {9, 8, 7, 6, 5};
    uint8_t msg[200], want[32], got[32];
    for (unsigned i = 0; i < sizeof msg; ++i) msg[i] = (uint8_t)(i * 7u + 1u);
    hmac_sha256_pre_t pre;
    hmac_sha256_precompute(&pre, key, sizeof key);
    for (size_t n = 0; n <= sizeof msg; ++n) {
        hmac_sha256(key, sizeof key, msg, n, want);
        hmac_sha256_pre(&pre, msg, n, got);
        assert_memory_equal(got, want, 32);
    }
}

static void test_hmac_sha256_rfc4231_cases(void **state)
{
    (void)state;
    uint8_t k[131], m[50];
    memset(k, 0x0b, 20);
    check_hmac(k, 20, "Hi There", 8, "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7");
    check_hmac((const uint8_t *)"Jefe", 4, "what do ya want for nothing?", 28,
               "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
    memset(k, 0xaa, 20);
    memset(m, 0xdd, 50);
    check_hmac(k, 20, m, 50, "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe");
    for (unsigned i = 0; i < 25; ++i) k[i] = (uint8_t)(i + 1);
    memset(m, 0xcd, 50);
    check_hmac(k, 25, m, 50, "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b");
    memset(k, 0x0c, 20);
    check_hmac(k, 20, "Test With Truncation", 20, "a3b6167473100ee06e0c796c2955552b");
    memset(k, 0xaa, 131);
    const char *m6 = "Test Using Larger Than Block-Size Key - Hash Key First";
    check_hmac(k, 131, m6, strlen(m6), "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54");
    const char *m7 = "This is a test using a larger than block-size key and a larger than "
                     "block-size data. The key needs to be hashed before being used by the "
                     "HMAC algorithm.";
    check_hmac(k, 131, m7, strlen(m7), "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2");
}

static void test_hmac_incremental_equals_one_shot(void **state)
{
    (void)state;
    const uint8_t key[32] = {1, 2, 3};
    uint8_t msg[300], want[32], got[32];
    for (unsigned i = 0; i < sizeof msg; ++i) msg[i] = (uint8_t)i;
    hmac_sha256(key, sizeof key, msg, sizeof msg, want);
    hmac_sha256_state_t st;
    hmac_sha256_init(&st, key, sizeof key);
    hmac_sha256_update(&st, msg, 100);
    hmac_sha256_update(&st, msg + 100, 200);
    hmac_sha256_final(&st, got);
    assert_memory_equal(got, want, 32);
}

/* The published SipHash-2-4 vectors (key 00..0f, message 00..n-1, tag as 8 bytes little endian);
 * n = 15 is the paper's worked example, 0xa129ca6149be45e5. */
static void test_siphash24_published_vectors(void **state)
{
    (void)state;
    static const struct {
        size_t n;
        uint8_t tag[8];
    } v[] = {
        {0, {0x31, 0x0e, 0x0e, 0xdd, 0x47, 0xdb, 0x6f, 0x72}},  {1, {0xfd, 0x67, 0xdc, 0x93, 0xc5, 0x39, 0xf8, 0x74}},
        {8, {0x62, 0x24, 0x93, 0x9a, 0x79, 0xf5, 0xf5, 0x93}},  {15, {0xe5, 0x45, 0xbe, 0x49, 0x61, 0xca, 0x29, 0xa1}},
        {63, {0x72, 0x45, 0x06, 0xeb, 0x4c, 0x32, 0x8a, 0x95}},
    };
    uint8_t key[16], msg[64];
    for (unsigned i = 0; i < 16; ++i) key[i] = (uint8_t)i;
    for (unsigned i = 0; i < 64; ++i) msg[i] = (uint8_t)i;
    assert_true(siphash24(key, msg, 15) == 0xa129ca6149be45e5ull);
    for (size_t k = 0; k < sizeof v / sizeof v[0]; ++k) {
        uint64_t t = siphash24(key, msg, v[k].n);
        uint8_t got[8];
        for (unsigned i = 0; i < 8; ++i) got[i] = (uint8_t)(t >> (8u * i));
        assert_memory_equal(got, v[k].tag, 8);
    }
}

/* Absorbing the words in several calls gives the one-call tag. */
static void test_siphash_words_in_pieces_equal_one_shot(void **state)
{
    (void)state;
    uint8_t key[16], msg[163];
    for (unsigned i = 0; i < sizeof key; ++i) key[i] = (uint8_t)(0xa0 + i);
    for (unsigned i = 0; i < sizeof msg; ++i) msg[i] = (uint8_t)(7 * i + 3);
    uint64_t want = siphash24(key, msg, sizeof msg);
    siphash_state_t st;
    siphash_init(&st, key);
    size_t words = sizeof msg / 8u, done = 0;
    while (done < words) {
        size_t k = words - done < 3u ? words - done : 3u;
        siphash_words(&st, msg + 8u * done, k);
        done += k;
    }
    assert_true(siphash_final(&st, msg + 8u * words, sizeof msg) == want);
    msg[100] ^= 1u;
    assert_true(siphash24(key, msg, sizeof msg) != want);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sha256_fips_180_4_vectors),
        cmocka_unit_test(test_sha256_million_a_in_odd_chunks),
        cmocka_unit_test(test_sha256_split_anywhere_equals_one_shot),
        cmocka_unit_test(test_sha256_rounds_in_slices_equal_the_compression),
        cmocka_unit_test(test_hmac_sha256_rfc4231_cases),
        cmocka_unit_test(test_hmac_incremental_equals_one_shot),
        cmocka_unit_test(test_hmac_precomputed_equals_plain_for_every_length),
        cmocka_unit_test(test_siphash24_published_vectors),
        cmocka_unit_test(test_siphash_words_in_pieces_equal_one_shot),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
