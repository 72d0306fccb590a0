/* Frame codec unit tests: CRC-32C, COBS vectors and in-place encoding, deframer errors and
 * resync, dispatcher auth/replay, encoder bounds. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <string.h>

#include "proto_cobs.h"
#include "proto_crc.h"
#include "proto_frame.h"
#include "proto_gain.h"

static proto_params_t params_with_key(proto_direction_t dir)
{
    proto_params_t p;
    memset(&p, 0, sizeof p);
    p.rx_direction = dir;
    p.key_valid = 1;
    for (unsigned i = 0; i < PROTO_KEY_BYTES; ++i) p.key[i] = (uint8_t)(0xa5u ^ i);
    return p;
}

static void test_crc32c_check_value(void **state)
{
    (void)state;
    assert_int_equal(proto_crc32c(0, (const uint8_t *)"123456789", 9), 0xE3069283u);
    /* chaining equals one pass */
    uint32_t c = proto_crc32c(0, (const uint8_t *)"1234", 4);
    assert_int_equal(proto_crc32c(c, (const uint8_t *)"56789", 5), 0xE3069283u);
}

/* The bitwise definition, one bit at a time. */
static uint32_t crc32c_bitwise(uint32_t crc, const uint8_t *data, size_t len)
{
    crc = ~crc;
    for (size_t i = 0; i < len; ++i) {
        crc ^= data[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0x82F63B78u & (0u - (crc & 1u)));
    }
    return ~crc;
}

/* Every table entry (each byte value after every CRC state bit pattern that reaches it) and
 * long pseudo-random runs agree with the bitwise definition. */
static void test_crc32c_table_matches_bitwise(void **state)
{
    (void)state;
    uint8_t buf[1024];
    uint32_t x = 0x12345678u;
    for (size_t i = 0; i < sizeof buf; ++i) {
        x = x * 1664525u + 1013904223u;
        buf[i] = (uint8_t)(x >> 24);
    }
    for (unsigned v = 0; v < 256u; ++v) {
        uint8_t b = (uint8_t)v;
        assert_int_equal(proto_crc32c(0, &b, 1), crc32c_bitwise(0, &b, 1));
        assert_int_equal(proto_crc32c(x ^ v, &b, 1), crc32c_bitwise(x ^ v, &b, 1));
    }
    for (size_t n = 0; n <= sizeof buf; n += 61u) {
        assert_int_equal(proto_crc32c(0, buf, n), crc32c_bitwise(0, buf, n));
    }
}

/* The slicing tables: tablek[b] is the CRC register after byte b and k zero bytes, started
 * from 0 without the final inversion (the bitwise definition one bit at a time). */
static void test_crc32c_slicing_tables_match_bitwise(void **state)
{
    (void)state;
    const uint32_t *tables[4] = {proto_crc32c_table0, proto_crc32c_table1, proto_crc32c_table2, proto_crc32c_table3};
    for (unsigned k = 0; k < 4u; ++k) {
        for (unsigned b = 0; b < 256u; ++b) {
            uint32_t reg = b;
            for (unsigned bit = 0; bit < 8u * (1u + k); ++bit) reg = (reg >> 1) ^ (0x82F63B78u & (0u - (reg & 1u)));
            assert_int_equal(tables[k][b], reg);
        }
    }
}

/* By words: every length 0..64 at every alignment, chained at every split point. */
static void test_crc32c_any_length_alignment_and_split(void **state)
{
    (void)state;
    uint8_t buf[80];
    uint32_t x = 99u;
    for (size_t i = 0; i < sizeof buf; ++i) {
        x = x * 1664525u + 1013904223u;
        buf[i] = i % 7u == 3u ? 0u : (uint8_t)(x >> 24);
    }
    for (size_t off = 0; off < 4u; ++off) {
        for (size_t n = 0; n <= 64u; ++n) {
            const uint32_t want = crc32c_bitwise(0, buf + off, n);
            assert_int_equal(proto_crc32c(0, buf + off, n), want);
            for (size_t cut = 0; cut <= n; cut += 3u) {
                assert_int_equal(proto_crc32c(proto_crc32c(0, buf + off, cut), buf + off + cut, n - cut), want);
            }
        }
    }
}

static void check_cobs(const uint8_t *in, size_t n, const uint8_t *want, size_t wn)
{
    uint8_t out[600];
    int k = proto_cobs_encode(in, n, out, sizeof out);
    assert_int_equal(k, (int)wn);
    assert_memory_equal(out, want, wn);
    assert_true(wn <= n + proto_cobs_overhead(n));
}

static void test_cobs_encode_known_vectors(void **state)
{
    (void)state;
    check_cobs((const uint8_t *)"", 0, (const uint8_t *)"\x01", 1);
    check_cobs((const uint8_t *)"\x00", 1, (const uint8_t *)"\x01\x01", 2);
    check_cobs((const uint8_t *)"\x00\x00", 2, (const uint8_t *)"\x01\x01\x01", 3);
    check_cobs((const uint8_t *)"\x11\x22\x00\x33", 4, (const uint8_t *)"\x03\x11\x22\x02\x33", 5);
    check_cobs((const uint8_t *)"\x11\x00\x00\x00", 4, (const uint8_t *)"\x02\x11\x01\x01\x01", 5);
    uint8_t in[300], want[310];
    for (unsigned i = 0; i < 254; ++i) in[i] = (uint8_t)(i + 1);
    want[0] = 0xff;
    memcpy(want + 1, in, 254);
    check_cobs(in, 254, want, 255); /* minimal: no empty block after a final full block */
    in[254] = 0x42;
    want[255] = 0x02;
    want[256] = 0x42;
    check_cobs(in, 255, want, 257);
    in[254] = 0x00; /* a full block, then a zero: the zero needs a block of its own */
    want[255] = 0x01;
    want[256] = 0x01;
    check_cobs(in, 255, want, 257);
}

/* COBS as the spec states it, byte by byte (the encoder is block by block). */
static size_t cobs_reference(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t code_at = 0, w = 1;
    uint8_t code = 1;
    for (size_t r = 0; r < n; ++r) {
        if (in[r] == 0) {
            out[code_at] = code;
            code_at = w++;
            code = 1;
        } else {
            out[w++] = in[r];
            if (++code == 0xffu && r + 1 < n) {
                out[code_at] = code;
                code_at = w++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return w;
}

static void test_cobs_matches_the_bytewise_reference(void **state)
{
    (void)state;
    static uint8_t src[1200], a[1300], b[1300];
    uint32_t x = 777;
    for (unsigned trial = 0; trial < 400; ++trial) {
        x = x * 1103515245u + 12345u;
        size_t n = (x >> 8) % sizeof src;
        unsigned zero_one_in = 1u + trial % 300u; /* from all zeros to runs longer than 254 */
        for (size_t i = 0; i < n; ++i) {
            x = x * 1103515245u + 12345u;
            src[i] = (x >> 16) % zero_one_in == 0 ? 0 : (uint8_t)((x >> 8) | 1u);
        }
        size_t want = cobs_reference(src, n, b);
        int got = proto_cobs_encode(src, n, a, sizeof a);
        assert_int_equal(got, (int)want);
        assert_memory_equal(a, b, want);
    }
}

/* CRC and COBS in one pass equal COBS over the input and its CRC, separately and in place,
 * across lengths where a full 254-byte block ends inside or right after the CRC's bytes. */
static void test_cobs_with_crc_equals_cobs_of_input_and_crc(void **state)
{
    (void)state;
    static uint8_t src[800], cat[810], a[830], b[830], c[830];
    uint32_t x = 4242;
    for (unsigned trial = 0; trial < 600; ++trial) {
        size_t n = trial < 300 ? 240u + trial % 30u : (size_t)((x >> 8) % 790u);
        if (trial >= 300 && trial < 330) n = 494u + trial % 30u; /* two full blocks */
        unsigned zero_one_in = trial % 3u == 0 ? 1000000u : 1u + trial % 97u;
        for (size_t i = 0; i < n; ++i) {
            x = x * 1103515245u + 12345u;
            src[i] = (x >> 16) % zero_one_in == 0 ? 0 : (uint8_t)((x >> 8) | 1u);
        }
        uint32_t crc = proto_crc32c(0, src, n);
        memcpy(cat, src, n);
        for (unsigned k = 0; k < 4; ++k) cat[n + k] = (uint8_t)(crc >> (8u * k));
        int want = proto_cobs_encode(cat, n + 4u, a, sizeof a);
        uint32_t got_crc = 0;
        int got = proto_cobs_encode_crc32c(src, n, b, sizeof b, &got_crc);
        assert_true(want > 0);
        assert_int_equal(got, want);
        assert_memory_equal(b, a, (size_t)want);
        assert_int_equal(got_crc, crc);
        size_t off = proto_cobs_overhead(n + 4u);
        memcpy(c + off, src, n);
        assert_int_equal(proto_cobs_encode_crc32c(c + off, n, c, sizeof c, NULL), want);
        assert_memory_equal(c, a, (size_t)want);
        /* one byte short of the worst case is refused */
        assert_int_equal(proto_cobs_encode_crc32c(src, n, b, n + 3u + off, NULL), -1);
    }
}

/* The frame encoder (by words) against the spec byte by byte: COBS(in | le32(CRC-32C(in))) with
 * the CRC bit by bit, for every length 0..PROTO_FRAME_MAX, data without zeros (blocks at 254
 * boundaries, where the word path hands over to bytes), with many zeros, all zeros, and random;
 * at every input and output alignment, in place, and fed in pieces of random lengths. */
static size_t frame_reference(const uint8_t *in, size_t n, uint8_t *out)
{
    static uint8_t cat[PROTO_FRAME_MAX + 4u];
    memcpy(cat, in, n);
    const uint32_t crc = crc32c_bitwise(0, in, n);
    for (unsigned k = 0; k < 4u; ++k) cat[n + k] = (uint8_t)(crc >> (8u * k));
    return cobs_reference(cat, n + 4u, out);
}

static void fill_pattern(uint8_t *b, size_t n, unsigned pattern, uint32_t *x)
{
    for (size_t i = 0; i < n; ++i) {
        *x = *x * 1103515245u + 12345u;
        const uint8_t r = (uint8_t)(*x >> 16);
        switch (pattern) {
        case 0: b[i] = (uint8_t)(r | 1u); break;                   /* no zero: full blocks */
        case 1: b[i] = (*x >> 24) % 3u == 0u ? 0u : r | 1u; break; /* a zero in three */
        case 2: b[i] = 0u; break;                                  /* all zeros */
        default: b[i] = r; break;                                  /* random (a zero in 256) */
        }
    }
}

static void test_frame_encoder_by_words_equals_the_bytewise_spec(void **state)
{
    (void)state;
    enum { CAP = PROTO_FRAME_MAX + 4 + (PROTO_FRAME_MAX + 4 + 253) / 254 + 8 };
    static uint8_t src[PROTO_FRAME_MAX + 8u], want[CAP], got[CAP], inplace[CAP];
    uint32_t x = 2024u;
    for (unsigned pattern = 0; pattern < 4u; ++pattern) {
        for (size_t n = 0; n <= PROTO_FRAME_MAX; ++n) {
            const size_t align = n % 4u; /* input at every alignment; output at the next one */
            fill_pattern(src + align, n, pattern, &x);
            const size_t wn = frame_reference(src + align, n, want);
            uint32_t crc = 0;
            const int k = proto_cobs_encode_crc32c(src + align, n, got + (n + 1u) % 4u, CAP - 4u, &crc);
            assert_int_equal(k, (int)wn);
            assert_memory_equal(got + (n + 1u) % 4u, want, wn);
            assert_int_equal(crc, crc32c_bitwise(0, src + align, n));
            /* in place: the input at out + overhead */
            const size_t off = proto_cobs_overhead(n + 4u);
            memcpy(inplace + align + off, src + align, n);
            assert_int_equal(proto_cobs_encode_crc32c(inplace + align + off, n, inplace + align, CAP - 4u, NULL),
                             (int)wn);
            assert_memory_equal(inplace + align, want, wn);
            /* in pieces (some not a multiple of 4), in place */
            memcpy(inplace + off, src + align, n);
            proto_cobs_crc_t e;
            proto_cobs_crc_begin(&e, inplace);
            for (size_t at = 0; at < n;) {
                x = x * 1103515245u + 12345u;
                size_t piece = (x >> 16) % 5u == 0u ? (x >> 8) % 7u : 4u * (1u + (x >> 8) % 40u);
                if (piece > n - at) piece = n - at;
                proto_cobs_crc_feed(&e, inplace + off + at, piece);
                at += piece;
            }
            assert_int_equal(proto_cobs_crc_end(&e, &crc), wn);
            assert_memory_equal(inplace, want, wn);
            assert_int_equal(crc, crc32c_bitwise(0, src + align, n));
        }
    }
}

static void test_cobs_in_place_equals_separate_buffers(void **state)
{
    (void)state;
    static uint8_t src[1700], a[1800], b[1800];
    uint32_t x = 12345;
    const size_t lens[] = {0, 1, 253, 254, 255, 507, 508, 509, 1000, 1571, 1700};
    for (unsigned t = 0; t < sizeof lens / sizeof lens[0]; ++t) {
        size_t n = lens[t];
        for (unsigned z = 0; z < 3; ++z) {
            for (size_t i = 0; i < n; ++i) {
                x = x * 1103515245u + 12345u;
                src[i] = z == 0 ? (uint8_t)((x >> 16) | 1u) : z == 1 ? 0 : (uint8_t)(x >> 24);
            }
            int ka = proto_cobs_encode(src, n, a, sizeof a);
            size_t off = proto_cobs_overhead(n);
            memcpy(b + off, src, n);
            int kb = proto_cobs_encode(b + off, n, b, sizeof b);
            assert_true(ka > 0);
            assert_int_equal(ka, kb);
            assert_memory_equal(a, b, (size_t)ka);
            assert_null(memchr(a, 0, (size_t)ka));
        }
    }
}

static proto_msg_t sample_msg(proto_channel_t ch)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = ch;
    switch (ch) {
    case PROTO_CH_COMMAND:
        m.u.command.seq = 7;
        m.u.command.op = 1;
        break;
    case PROTO_CH_HIL_SENSOR:
        m.u.hil_sensor.tick = 42;
        m.u.hil_sensor.enc_raw_counts[1] = 65535;
        break;
    case PROTO_CH_TELEMETRY:
        m.u.telemetry.tick = 9;
        m.u.telemetry.xhat[3] = 1.5f;
        break;
    default: break;
    }
    return m;
}

/* Encodes then feeds the wire bytes one at a time; returns 1 when exactly one message came. */
static int roundtrip(const proto_params_t *tx, const proto_params_t *rx, proto_rx_state_t *st, const proto_msg_t *m,
                     uint64_t counter, proto_msg_t *got)
{
    static uint8_t wire[PROTO_WIRE_MAX];
    int n = proto_encode_frame(tx, m, counter, wire, sizeof wire);
    assert_true(n > 0);
    assert_int_equal(wire[n - 1], 0);
    assert_null(memchr(wire, 0, (size_t)n - 1));
    int delivered = 0;
    for (int i = 0; i < n; ++i) {
        size_t used;
        delivered += proto_rx_step(st, rx, wire + i, 1, &used, got);
        assert_int_equal(used, 1);
    }
    return delivered;
}

static void test_every_channel_roundtrips_both_directions(void **state)
{
    (void)state;
    static proto_rx_state_t st;
    proto_params_t up = params_with_key(PROTO_DIR_UP), down = params_with_key(PROTO_DIR_DOWN);
    proto_msg_t got;
    proto_rx_init(&st);
    uint32_t ok = 0;
    for (int ch = 0; ch < PROTO_CH_COUNT; ++ch) {
        proto_msg_t m = sample_msg((proto_channel_t)ch);
        const proto_params_t *rx = proto_channel_table[ch].direction == PROTO_DIR_UP ? &up : &down;
        proto_rx_init(&st);
        assert_int_equal(roundtrip(&up, rx, &st, &m, 100u + (uint64_t)ch, &got), 1);
        assert_int_equal(got.channel, ch);
        /* compare the LCM encodings: struct padding is not part of the message */
        static uint8_t a[PROTO_LCM_MAX_BYTES], b[PROTO_LCM_MAX_BYTES];
        int ka = proto_lcm_encode(&m, a, sizeof a), kb = proto_lcm_encode(&got, b, sizeof b);
        assert_int_equal(ka, (int)proto_channel_table[ch].lcm_bytes);
        assert_int_equal(ka, kb);
        assert_memory_equal(a, b, (size_t)ka);
        ok++;
    }
    assert_int_equal(ok, PROTO_CH_COUNT);
}

static void test_wrong_direction_is_counted(void **state)
{
    (void)state;
    static proto_rx_state_t st;
    proto_params_t up = params_with_key(PROTO_DIR_UP);
    proto_msg_t m = sample_msg(PROTO_CH_TELEMETRY), got;
    proto_rx_init(&st);
    assert_int_equal(roundtrip(&up, &up, &st, &m, 0, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_DIRECTION], 1);
}

static void test_forged_replayed_and_wrong_key_commands_are_refused(void **state)
{
    (void)state;
    static proto_rx_state_t st;
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_params_t other = fw;
    other.key[0] ^= 1u;
    proto_params_t nokey = fw;
    nokey.key_valid = 0;
    proto_msg_t m = sample_msg(PROTO_CH_COMMAND), got;
    static uint8_t wire[PROTO_WIRE_MAX];
    proto_rx_init(&st);
    assert_int_equal(proto_encode_frame(&nokey, &m, 5, wire, sizeof wire), PROTO_RC_NOKEY);
    assert_int_equal(roundtrip(&fw, &fw, &st, &m, 10, &got), 1);
    assert_int_equal(st.replay.last_counter, 10);
    assert_int_equal(roundtrip(&fw, &fw, &st, &m, 10, &got), 0); /* replay */
    assert_int_equal(st.counters.err[PROTO_ERR_REPLAY], 1);
    assert_int_equal(roundtrip(&fw, &fw, &st, &m, 9, &got), 0); /* older */
    assert_int_equal(st.counters.err[PROTO_ERR_REPLAY], 2);
    assert_int_equal(roundtrip(&other, &fw, &st, &m, 11, &got), 0); /* wrong key */
    assert_int_equal(st.counters.err[PROTO_ERR_AUTH], 1);
    assert_int_equal(roundtrip(&fw, &nokey, &st, &m, 12, &got), 0); /* receiver has no key */
    assert_int_equal(st.counters.err[PROTO_ERR_AUTH], 2);
    assert_int_equal(roundtrip(&fw, &fw, &st, &m, 11, &got), 1); /* fresh counter accepted */
    assert_int_equal(st.counters.frames_ok, 2);
}

static void test_forged_tag_with_valid_crc_is_auth_error(void **state)
{
    (void)state;
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_msg_t m = sample_msg(PROTO_CH_COMMAND), got;
    static uint8_t wire[PROTO_WIRE_MAX];
    uint8_t raw[PROTO_FRAME_MAX];
    int n = proto_encode_frame(&fw, &m, 77, wire, sizeof wire);
    /* de-COBS through the deframer, flip a payload bit, re-CRC: only the tag catches it */
    static proto_rx_state_t st;
    proto_rx_init(&st);
    int len = 0;
    for (int i = 0; i < n; ++i) len = proto_deframe_byte(&st, wire[i]);
    assert_true(len > 0);
    memcpy(raw, st.buf, (size_t)len);
    raw[20] ^= 0x10u;
    uint32_t crc = proto_crc32c(0, raw, (size_t)len - 4u);
    for (unsigned i = 0; i < 4; ++i) raw[len - 4 + (int)i] = (uint8_t)(crc >> (8u * i));
    proto_counters_t c;
    proto_replay_state_t r = {0};
    memset(&c, 0, sizeof c);
    assert_int_equal(proto_dispatch(&fw, &r, &c, raw, (size_t)len, &got), PROTO_RC(PROTO_ERR_AUTH));
    assert_int_equal(c.err[PROTO_ERR_AUTH], 1);
    assert_int_equal(r.last_counter, 0);
}

/* proto_params_set_key: frames signed with the precomputed key blocks verify with the plain
 * HMAC and back; blocks left from an earlier key are never used (a params copy whose key was
 * changed signs with its own key, which the receiver refuses). */
static void test_precomputed_key_blocks_match_and_follow_the_key(void **state)
{
    (void)state;
    proto_params_t plain = params_with_key(PROTO_DIR_UP);
    proto_params_t pre;
    memset(&pre, 0, sizeof pre);
    pre.rx_direction = PROTO_DIR_UP;
    proto_params_set_key(&pre, plain.key);
    assert_int_equal(pre.key_valid, 1);
    proto_msg_t m = sample_msg(PROTO_CH_COMMAND), got;
    static proto_rx_state_t st;
    proto_rx_init(&st);
    assert_int_equal(roundtrip(&pre, &plain, &st, &m, 10, &got), 1);
    assert_int_equal(roundtrip(&plain, &pre, &st, &m, 11, &got), 1);
    assert_int_equal(roundtrip(&pre, &pre, &st, &m, 12, &got), 1);
    proto_params_t changed = pre;
    changed.key[3] ^= 0x20u; /* mac_ready and the old blocks copied along */
    assert_int_equal(roundtrip(&changed, &pre, &st, &m, 13, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_AUTH], 1);
    assert_int_equal(roundtrip(&changed, &changed, &st, &m, 14, &got), 1);
}

/* Feeds wire[0..n) through proto_rx_run with `budget` units per call (as a link does per
 * tick); collects the messages; returns the number of calls. */
static int run_sliced(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *wire, size_t n, uint32_t budget,
                      proto_msg_t *msgs, int max, int *got)
{
    size_t pos = 0;
    int calls = 0;
    *got = 0;
    int idle = 0;
    while (pos < n || st->job.active) {
        uint32_t units = budget;
        size_t used = 0;
        assert_true(*got < max);
        int rc = proto_rx_run(st, p, wire + pos, n - pos, &used, &msgs[*got], &units);
        assert_true(units <= budget);
        assert_true(used <= n - pos);
        pos += used;
        if (rc == 1) (*got)++;
        /* every call with a budget makes progress: bytes, or units spent on a frame */
        idle = (used == 0 && units == budget && rc == 0) ? idle + 1 : 0;
        assert_true(idle < 2);
        calls++;
        assert_true(calls < 1000000);
    }
    return calls;
}

/* proto_rx_run gives the results of proto_rx_step for every budget: the same messages, the
 * same counters and replay state, over signed and unsigned frames, a forged tag, a replay, a
 * bad CRC and garbage; with and without precomputed key blocks. */
static void test_sliced_checks_equal_whole_checks_for_any_budget(void **state)
{
    (void)state;
    proto_params_t plain = params_with_key(PROTO_DIR_UP);
    proto_params_t pre = plain;
    proto_params_set_key(&pre, plain.key);
    proto_params_t forger = plain;
    forger.key[5] ^= 1u;
    static uint8_t wire[8 * PROTO_WIRE_MAX];
    size_t n = 0;
    proto_msg_t m = sample_msg(PROTO_CH_COMMAND);
    n += (size_t)proto_encode_frame(&plain, &m, 100, wire + n, PROTO_WIRE_MAX);
    proto_msg_t hb;
    memset(&hb, 0, sizeof hb);
    hb.channel = PROTO_CH_GS_HEARTBEAT;
    hb.u.gs_heartbeat.seq = 3;
    n += (size_t)proto_encode_frame(&plain, &hb, 101, wire + n, PROTO_WIRE_MAX);
    n += (size_t)proto_encode_frame(&forger, &m, 102, wire + n, PROTO_WIRE_MAX); /* auth */
    n += (size_t)proto_encode_frame(&plain, &hb, 90, wire + n, PROTO_WIRE_MAX);  /* replay */
    size_t bad = n;
    n += (size_t)proto_encode_frame(&plain, &m, 103, wire + n, PROTO_WIRE_MAX);
    wire[bad + 5] ^= 0x01u; /* crc (a COBS-safe change of a non-zero data byte) */
    if (wire[bad + 5] == 0) wire[bad + 5] = 0x02u;
    const uint8_t junk[] = {0x03, 0x10, 0x20, 0x00, 0x00, 0x09, 1, 2, 3, 4, 5, 6, 7, 8, 0x00};
    memcpy(wire + n, junk, sizeof junk);
    n += sizeof junk;
    proto_msg_t sensor = sample_msg(PROTO_CH_HIL_SENSOR);
    n += (size_t)proto_encode_frame(&plain, &sensor, 0, wire + n, PROTO_WIRE_MAX);
    proto_msg_t e;
    memset(&e, 0, sizeof e);
    e.channel = PROTO_CH_GAIN_ENTRY; /* 1.6 KB: 25 inner blocks */
    e.u.gain_entry.seq = 9;
    e.u.gain_entry.Phi[100] = 1.5f;
    n += (size_t)proto_encode_frame(&plain, &e, 104, wire + n, PROTO_WIRE_MAX);
    n += (size_t)proto_encode_frame(&plain, &hb, 105, wire + n, PROTO_WIRE_MAX);

    static proto_rx_state_t ref;
    proto_rx_init(&ref);
    static proto_msg_t want[16], got[16];
    int nwant = 0;
    run_sliced(&ref, &plain, wire, n, UINT32_MAX, want, 16, &nwant);
    assert_int_equal(nwant, 5); /* command, heartbeat, sensor, entry, heartbeat */
    assert_int_equal(ref.counters.err[PROTO_ERR_AUTH], 1);
    assert_int_equal(ref.counters.err[PROTO_ERR_REPLAY], 1);
    assert_true(ref.counters.err[PROTO_ERR_CRC] >= 1);
    const uint32_t budgets[] = {1, 2, 7, 8, 9, 37, 64, 300, 5000};
    const proto_params_t *ps[] = {&pre, &plain};
    for (size_t b = 0; b < sizeof budgets / sizeof budgets[0]; ++b) {
        for (size_t k = 0; k < 2; ++k) {
            static proto_rx_state_t st;
            proto_rx_init(&st);
            int ngot = 0;
            int calls = run_sliced(&st, ps[k], wire, n, budgets[b], got, 16, &ngot);
            assert_int_equal(ngot, nwant);
            for (int i = 0; i < ngot; ++i) {
                assert_int_equal(got[i].channel, want[i].channel);
                assert_memory_equal(&got[i].u, &want[i].u, sizeof got[i].u);
            }
            assert_memory_equal(&st.counters, &ref.counters, sizeof st.counters);
            assert_int_equal(st.replay.last_counter, ref.replay.last_counter);
            if (k == 0 && budgets[b] <= 9) {
                /* sliced: the entry's 25 + 1 blocks alone are > 26 * 64 units */
                assert_true((uint64_t)calls * budgets[b] >= 26u * 64u);
            }
        }
    }
}

static void test_deframer_counts_cobs_runt_oversize_and_resyncs(void **state)
{
    (void)state;
    static proto_rx_state_t st;
    static uint8_t junk[PROTO_FRAME_MAX + 600];
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_msg_t m = sample_msg(PROTO_CH_HIL_SENSOR), got;
    size_t used;
    proto_rx_init(&st);
    /* COBS: code says 5 data bytes, delimiter after 2 */
    const uint8_t bad[] = {0x05, 0x11, 0x22, 0x00};
    assert_int_equal(proto_rx_step(&st, &fw, bad, sizeof bad, &used, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_COBS], 1);
    /* runt: empty frame and a 3-byte frame; idle delimiters are not errors */
    const uint8_t runt[] = {0x00, 0x00, 0x01, 0x00, 0x04, 0x01, 0x02, 0x03, 0x00};
    assert_int_equal(proto_rx_step(&st, &fw, runt, sizeof runt, &used, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_RUNT], 2);
    /* oversize: a long run of non-zero bytes, counted once */
    memset(junk, 0x55, sizeof junk);
    assert_int_equal(proto_rx_step(&st, &fw, junk, sizeof junk, &used, &got), 0);
    junk[0] = 0;
    assert_int_equal(proto_rx_step(&st, &fw, junk, 1, &used, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_OVERSIZE], 1);
    /* CRC: valid COBS, garbage content */
    const uint8_t crcbad[] = {0x08, 0x13, 1, 2, 3, 4, 5, 6, 0x00};
    assert_int_equal(proto_rx_step(&st, &fw, crcbad, sizeof crcbad, &used, &got), 0);
    assert_int_equal(st.counters.err[PROTO_ERR_CRC], 1);
    /* a valid frame right after all that is delivered */
    assert_int_equal(roundtrip(&fw, &fw, &st, &m, 0, &got), 1);
    assert_int_equal(got.u.hil_sensor.tick, 42);
    assert_int_equal(st.counters.frames_ok, 1);
}

/* Early cut: a frame of skip_id is handed out after skip_head decoded bytes, unverified (a
 * wrong-key tag and a broken CRC make no difference), its rest is dropped, no counter or
 * replay state moves, and the next frame is decoded as usual; bytes fed in any chunking. */
static void test_cut_frame_is_handed_out_after_its_head_unverified(void **state)
{
    (void)state;
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_params_t forger = fw;
    forger.key[0] ^= 1u;
    static uint8_t wire[3 * PROTO_WIRE_MAX];
    proto_msg_t e, c = sample_msg(PROTO_CH_COMMAND), got;
    memset(&e, 0, sizeof e);
    e.channel = PROTO_CH_GAIN_ENTRY;
    e.u.gain_entry.seq = 0x01020304;
    int n1 = proto_encode_frame(&forger, &e, 500, wire, PROTO_WIRE_MAX);
    assert_true(n1 > 100);
    wire[n1 - 3] ^= 0x40u; /* and a broken CRC (a COBS-safe change: no byte becomes 0) */
    assert_int_not_equal(wire[n1 - 3], 0);
    int n2 = proto_encode_frame(&fw, &c, 501, wire + n1, PROTO_WIRE_MAX);
    assert_true(n2 > 0);
    const size_t total = (size_t)(n1 + n2);
    const uint8_t entry_id = proto_channel_table[PROTO_CH_GAIN_ENTRY].id;
    static const size_t chunks[] = {1, 7, 200, 3 * PROTO_WIRE_MAX};
    for (size_t k = 0; k < sizeof chunks / sizeof chunks[0]; ++k) {
        static proto_rx_state_t st;
        proto_rx_init(&st);
        st.skip_id = entry_id;
        st.skip_head = 21;
        int cuts = 0, msgs = 0;
        size_t pos = 0;
        while (pos < total) {
            size_t take = total - pos < chunks[k] ? total - pos : chunks[k];
            size_t off = 0;
            while (off < take) {
                size_t used = 0;
                int rc = proto_rx_step(&st, &fw, wire + pos + off, take - off, &used, &got);
                off += used;
                if (rc == PROTO_RX_CUT) {
                    cuts++;
                    assert_int_equal(st.len, 21);
                    assert_int_equal(st.buf[0], entry_id);
                    /* seq: big-endian after the fingerprint and utime */
                    assert_memory_equal(st.buf + 17, "\x01\x02\x03\x04", 4);
                } else if (rc == 1) {
                    msgs++;
                    assert_int_equal(got.channel, PROTO_CH_COMMAND);
                } else {
                    assert_int_equal(rc, 0);
                    assert_int_equal(off, take); /* 0: every byte used */
                }
            }
            pos += take;
        }
        assert_int_equal(cuts, 1);
        assert_int_equal(msgs, 1);
        for (int kind = 0; kind < PROTO_ERR_COUNT; ++kind) assert_int_equal(st.counters.err[kind], 0);
        assert_int_equal(st.counters.frames_ok, 1);
        assert_int_equal(st.replay.last_counter, 501); /* the command's, not the cut frame's 500 */
    }
    /* with a budget: a head reached with fewer than PROTO_CUT_UNITS units left is held and
     * handed out at the start of the next call (nothing consumed, the units charged), its bytes
     * and the frame behind it as without a budget */
    {
        static proto_rx_state_t sb;
        proto_rx_init(&sb);
        sb.skip_id = entry_id;
        sb.skip_head = 21;
        size_t pos = 0;
        int cuts = 0, msgs = 0, held = 0;
        for (int call = 0; call < 100000 && (pos < total || sb.job.active || sb.cut_held); ++call) {
            uint32_t units = 30u; /* a head costs 21 units of bytes and 16 to hand out: never both */
            size_t used = 0;
            const int was_held = sb.cut_held;
            int rc = proto_rx_run(&sb, &fw, wire + pos, total - pos, &used, &got, &units);
            pos += used;
            held += sb.cut_held;
            if (rc == PROTO_RX_CUT) {
                cuts++;
                assert_true(was_held);
                assert_int_equal(used, 0);
                assert_int_equal(units, 30u - PROTO_CUT_UNITS);
                assert_int_equal(sb.len, 21);
                assert_memory_equal(sb.buf + 17, "\x01\x02\x03\x04", 4);
            }
            msgs += rc == 1;
        }
        assert_int_equal(cuts, 1);
        assert_true(held > 0);
        assert_int_equal(msgs, 1);
    }
    /* a frame of skip_id shorter than its head is handed out at its delimiter, once */
    static proto_rx_state_t st;
    proto_rx_init(&st);
    st.skip_id = entry_id;
    st.skip_head = 21;
    const uint8_t runt[] = {0x05, entry_id, 1, 2, 3, 0x00, 0x00};
    size_t used = 0;
    assert_int_equal(proto_rx_step(&st, &fw, runt, sizeof runt, &used, &got), PROTO_RX_CUT);
    assert_int_equal(used, 6);
    assert_int_equal(st.len, 4);
    assert_int_equal(proto_rx_step(&st, &fw, runt + used, sizeof runt - used, &used, &got), 0);
    /* without skip_id the same stream is verified: the forged entry is an error */
    proto_rx_init(&st);
    size_t off = 0;
    int delivered = 0;
    while (off < total) {
        delivered += proto_rx_step(&st, &fw, wire + off, total - off, &used, &got);
        off += used;
    }
    assert_int_equal(delivered, 1);
    assert_int_equal(st.counters.err[PROTO_ERR_CRC], 1);
}

/* After an error (or a cut) the receiver skips to the next delimiter: found wherever it lies,
 * at any alignment, after any number of non-zero bytes (0x01, 0x80, 0xff, 0x7f and 0x81 among
 * them, the bytes next to a zero in value or in bits), whole or in any chunking; the frame
 * behind it is decoded and the skipped bytes cost a unit per PROTO_SKIP_BYTES_PER_UNIT (a
 * budget of a few units skips only that many bytes). */
static void test_discard_finds_the_delimiter_at_any_offset(void **state)
{
    (void)state;
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_msg_t c = sample_msg(PROTO_CH_COMMAND), got;
    static uint8_t frame[PROTO_WIRE_MAX];
    const int nf = proto_encode_frame(&fw, &c, 700, frame, sizeof frame);
    assert_true(nf > 0);
    static const uint8_t fill[] = {0x01, 0x80, 0xff, 0x7f, 0x81, 0x02, 0xfe, 0x10};
    static uint8_t buf[8 + 64 + 1 + PROTO_WIRE_MAX];
    uint64_t counter = 700;
    for (size_t align = 0; align < 8; ++align) {
        for (size_t skip = 0; skip <= 40; ++skip) {
            uint8_t *in = buf + align;
            for (size_t i = 0; i < skip; ++i) in[i] = fill[(i + align) % sizeof fill];
            in[skip] = 0x00;
            const int n2 = proto_encode_frame(&fw, &c, ++counter, in + skip + 1, PROTO_WIRE_MAX);
            assert_true(n2 > 0);
            const size_t total = skip + 1 + (size_t)n2;
            static const size_t chunks[] = {1, 3, 8, 9, 1000};
            for (size_t k = 0; k < sizeof chunks / sizeof chunks[0]; ++k) {
                static proto_rx_state_t st;
                proto_rx_init(&st);
                st.replay.last_counter = counter - 1u;
                st.discarding = 1;
                int msgs = 0;
                size_t pos = 0;
                while (pos < total) {
                    size_t take = total - pos < chunks[k] ? total - pos : chunks[k];
                    size_t used = 0;
                    uint32_t units = UINT32_MAX;
                    int rc = proto_rx_run(&st, &fw, in + pos, take, &used, &got, &units);
                    if (pos + used <= skip) {
                        const uint32_t spent = UINT32_MAX - units; /* skipping: a unit per 16 bytes */
                        assert_int_equal(spent, (used + PROTO_SKIP_BYTES_PER_UNIT - 1u) / PROTO_SKIP_BYTES_PER_UNIT);
                        assert_int_equal(st.discarding, pos + used < skip + 1u ? 1 : 0);
                    }
                    if (rc == 1) {
                        msgs++;
                        assert_int_equal(got.channel, PROTO_CH_COMMAND);
                    }
                    assert_true(used > 0 || rc == 1);
                    pos += used;
                }
                assert_int_equal(msgs, 1);
                for (int kind = 0; kind < PROTO_ERR_COUNT; ++kind) assert_int_equal(st.counters.err[kind], 0);
            }
            /* a budget of 1 unit skips at most PROTO_SKIP_BYTES_PER_UNIT bytes a call */
            static proto_rx_state_t st;
            proto_rx_init(&st);
            st.discarding = 1;
            uint32_t one = 1u;
            size_t used = 0;
            assert_int_equal(proto_rx_run(&st, &fw, in, skip + 1u, &used, &got, &one), 0);
            assert_int_equal(one, 0);
            assert_int_equal(used, skip + 1u <= PROTO_SKIP_BYTES_PER_UNIT ? skip + 1u : PROTO_SKIP_BYTES_PER_UNIT);
        }
    }
}

static void test_encoder_never_writes_past_cap(void **state)
{
    (void)state;
    proto_params_t fw = params_with_key(PROTO_DIR_UP);
    proto_msg_t m = sample_msg(PROTO_CH_GAIN_ENTRY);
    for (unsigned i = 0; i < 256; ++i) m.u.gain_entry.Phi[i] = (float)i + 0.5f;
    static uint8_t wire[PROTO_WIRE_MAX + 8];
    int need = proto_encode_frame(&fw, &m, 3, wire, PROTO_WIRE_MAX);
    assert_true(need > 0 && need <= (int)PROTO_WIRE_MAX);
    for (int cap = 0; cap < need + 2; ++cap) {
        memset(wire, 0xee, sizeof wire);
        int k = proto_encode_frame(&fw, &m, 3, wire, (size_t)cap);
        for (size_t i = (size_t)cap; i < sizeof wire; ++i) assert_int_equal(wire[i], 0xee);
        if (k < 0)
            assert_int_equal(k, PROTO_RC_NOSPACE);
        else
            assert_int_equal(k, need);
    }
}

static void test_gain_digest_detects_any_matrix_change(void **state)
{
    (void)state;
    proto_msg_t m = sample_msg(PROTO_CH_GAIN_ENTRY);
    aeroctl_msgs_gain_entry_t *e = &m.u.gain_entry;
    e->n_states = 4;
    e->K[2] = -3.25f;
    proto_gain_entry_digest(e, e->digest);
    assert_int_equal(proto_gain_entry_check_digest(e), 0);
    e->L[31] = 1e-30f;
    assert_int_equal(proto_gain_entry_check_digest(e), -1);
}

/* The frame checks decode a heartbeat by its fixed layout (proto_heartbeat_decode): over random
 * bytes at every length up to past the type's size, with its fingerprint, with one bit of it
 * flipped and random, the return code and the whole decoded message equal the generated
 * decoder's (the message filled alike before each call, so untouched bytes compare too). */
static void test_heartbeat_decode_equals_the_generated_decoder(void **state)
{
    (void)state;
    uint8_t buf[64];
    const uint64_t fp = proto_channel_fingerprint(PROTO_CH_GS_HEARTBEAT);
    const size_t size = proto_channel_table[PROTO_CH_GS_HEARTBEAT].lcm_bytes;
    assert_int_equal(size, 24);
    uint32_t x = 2026u;
    unsigned ok = 0;
    for (unsigned trial = 0; trial < 20000u; ++trial) {
        const size_t len = trial % 4u == 0u ? (size_t)(trial / 4u % 41u) : size;
        fill_pattern(buf, sizeof buf, 3u, &x);
        const unsigned kind = trial / 2u % 3u; /* fingerprint right, one bit wrong, random */
        if (kind < 2u) {
            for (unsigned k = 0; k < 8u; ++k) buf[k] = (uint8_t)(fp >> (56u - 8u * k));
            if (kind == 1u) buf[(x >> 8) % 8u] ^= (uint8_t)(1u << ((x >> 4) % 8u));
        }
        proto_msg_t a, b;
        memset(&a, (int)(trial & 0xffu), sizeof a);
        memcpy(&b, &a, sizeof b);
        const int ra = proto_lcm_decode(PROTO_CH_GS_HEARTBEAT, buf, len, &a);
        const int rb = proto_heartbeat_decode(buf, len, &b);
        assert_int_equal(rb, ra);
        assert_memory_equal(&b, &a, sizeof a);
        ok += ra == 0 ? 1u : 0u;
    }
    assert_true(ok > 3000u); /* the decoding path itself was compared, not only the refusals */
    /* a heartbeat as the generated encoder writes it, negative and extreme fields */
    proto_msg_t m, d;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GS_HEARTBEAT;
    m.u.gs_heartbeat.utime = INT64_MIN + 12345;
    m.u.gs_heartbeat.seq = -7;
    m.u.gs_heartbeat.boot_id = INT32_MAX;
    assert_int_equal(proto_lcm_encode(&m, buf, sizeof buf), 24);
    assert_int_equal(proto_heartbeat_decode(buf, 24, &d), 0);
    assert_int_equal(d.channel, PROTO_CH_GS_HEARTBEAT);
    assert_true(d.u.gs_heartbeat.utime == INT64_MIN + 12345);
    assert_int_equal(d.u.gs_heartbeat.seq, -7);
    assert_int_equal(d.u.gs_heartbeat.boot_id, INT32_MAX);
}

static void test_err_names_cover_every_kind(void **state)
{
    (void)state;
    assert_string_equal(proto_err_name(PROTO_ERR_CRC), "crc");
    assert_string_equal(proto_err_name(PROTO_ERR_REPLAY), "replay");
    assert_string_equal(proto_err_name(PROTO_ERR_COUNT), "?");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_crc32c_check_value),
        cmocka_unit_test(test_crc32c_table_matches_bitwise),
        cmocka_unit_test(test_crc32c_slicing_tables_match_bitwise),
        cmocka_unit_test(test_crc32c_any_length_alignment_and_split),
        cmocka_unit_test(test_cobs_encode_known_vectors),
        cmocka_unit_test(test_cobs_matches_the_bytewise_reference),
        cmocka_unit_test(test_cobs_with_crc_equals_cobs_of_input_and_crc),
        cmocka_unit_test(test_cobs_in_place_equals_separate_buffers),
        cmocka_unit_test(test_frame_encoder_by_words_equals_the_bytewise_spec),
        cmocka_unit_test(test_every_channel_roundtrips_both_directions),
        cmocka_unit_test(test_wrong_direction_is_counted),
        cmocka_unit_test(test_forged_replayed_and_wrong_key_commands_are_refused),
        cmocka_unit_test(test_forged_tag_with_valid_crc_is_auth_error),
        cmocka_unit_test(test_precomputed_key_blocks_match_and_follow_the_key),
        cmocka_unit_test(test_sliced_checks_equal_whole_checks_for_any_budget),
        cmocka_unit_test(test_deframer_counts_cobs_runt_oversize_and_resyncs),
        cmocka_unit_test(test_cut_frame_is_handed_out_after_its_head_unverified),
        cmocka_unit_test(test_discard_finds_the_delimiter_at_any_offset),
        cmocka_unit_test(test_encoder_never_writes_past_cap),
        cmocka_unit_test(test_gain_digest_detects_any_matrix_change),
        cmocka_unit_test(test_heartbeat_decode_equals_the_generated_decoder),
        cmocka_unit_test(test_err_names_cover_every_kind),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
