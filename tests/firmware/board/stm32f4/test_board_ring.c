/* test_board_ring.c: host tests of the STM32F4 board's SPSC byte ring (wrap-around, full/empty, concurrent producer/consumer)
 * and of its servo pulse to timer ticks conversion (pwm_ticks.h). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <pthread.h>

#include <cmocka.h>

#include "board_ring.h"
#include "pwm_ticks.h"

static void test_ring_init_rejects_sizes_that_are_not_powers_of_two(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[16];
    assert_int_equal(board_ring_init(&r, store, 12), -1);
    assert_int_equal(board_ring_init(&r, store, 1), -1);
    assert_int_equal(board_ring_init(&r, NULL, 16), -1);
    assert_int_equal(board_ring_init(&r, store, 16), 0);
    assert_int_equal(board_ring_used(&r), 0);
    assert_int_equal(board_ring_free(&r), 16);
}

static void test_ring_put_stops_when_full_and_get_when_empty(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[8];
    uint8_t src[12];
    uint8_t dst[12] = {0};
    for (int i = 0; i < 12; i++) {
        src[i] = (uint8_t)(0xA0 + i);
    }
    assert_int_equal(board_ring_init(&r, store, 8), 0);
    assert_int_equal(board_ring_put(&r, src, 12), 8);
    assert_false(board_ring_put_byte(&r, 0x55));
    assert_int_equal(board_ring_free(&r), 0);
    assert_int_equal(board_ring_get(&r, dst, 12), 8);
    assert_memory_equal(dst, src, 8);
    uint8_t b = 0;
    assert_false(board_ring_get_byte(&r, &b));
}

static void test_ring_keeps_order_across_index_wrap(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[8];
    assert_int_equal(board_ring_init(&r, store, 8), 0);
    /* Start near the 2^32 index wrap so both the mask wrap and the integer wrap happen. */
    atomic_store(&r.head, 0xFFFFFFFAu);
    atomic_store(&r.tail, 0xFFFFFFFAu);
    uint8_t next_in = 0;
    uint8_t next_out = 0;
    for (int round = 0; round < 100; round++) {
        uint8_t chunk[5];
        for (int i = 0; i < 5; i++) {
            chunk[i] = (uint8_t)(next_in + i);
        }
        size_t n = board_ring_put(&r, chunk, 5);
        next_in = (uint8_t)(next_in + n);
        uint8_t out[3];
        size_t m = board_ring_get(&r, out, 3);
        for (size_t i = 0; i < m; i++) {
            assert_int_equal(out[i], (uint8_t)(next_out + i));
        }
        next_out = (uint8_t)(next_out + m);
        assert_true(board_ring_used(&r) <= 8);
    }
}

/* peek gives the contiguous run from the tail (never past the end of the storage), skip frees
 * part of it; order holds across the storage and the 2^32 index wrap. */
static void test_ring_peek_gives_contiguous_runs_in_order(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[8];
    assert_int_equal(board_ring_init(&r, store, 8), 0);
    atomic_store(&r.head, 0xFFFFFFFBu);
    atomic_store(&r.tail, 0xFFFFFFFBu);
    const uint8_t *p = NULL;
    assert_int_equal(board_ring_peek(&r, &p), 0);
    uint8_t src[6] = {1, 2, 3, 4, 5, 6};
    assert_int_equal(board_ring_put(&r, src, 6), 6);
    /* tail at storage index 3: a run of 5 to the end, then 1 from the start */
    assert_int_equal(board_ring_peek(&r, &p), 5);
    assert_ptr_equal(p, store + 3);
    assert_memory_equal(p, src, 5);
    board_ring_skip(&r, 2);
    assert_int_equal(board_ring_used(&r), 4);
    assert_int_equal(board_ring_peek(&r, &p), 3);
    assert_memory_equal(p, src + 2, 3);
    board_ring_skip(&r, 3);
    assert_int_equal(board_ring_peek(&r, &p), 1);
    assert_ptr_equal(p, store);
    assert_int_equal(p[0], 6);
    board_ring_skip(&r, 1);
    assert_int_equal(board_ring_peek(&r, &p), 0);
    assert_int_equal(board_ring_free(&r), 8);
    uint8_t out[8];
    uint8_t src2[8] = {9, 8, 7, 6, 5, 4, 3, 2};
    assert_int_equal(board_ring_put(&r, src2, 8), 8);
    assert_int_equal(board_ring_peek(&r, &p), 7); /* tail at storage index 1 */
    board_ring_skip(&r, 1);
    assert_int_equal(board_ring_get(&r, out, 8), 7);
    assert_memory_equal(out, src2 + 1, 7);
}

#define STREAM_BYTES 200000u

static void *producer(void *arg)
{
    board_ring_t *r = arg;
    uint32_t i = 0;
    while (i < STREAM_BYTES) {
        uint8_t b = (uint8_t)(i * 7u + (i >> 8));
        if (board_ring_put_byte(r, b)) {
            i++;
        }
    }
    return NULL;
}

static void test_ring_concurrent_stream_arrives_intact(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[64];
    assert_int_equal(board_ring_init(&r, store, 64), 0);
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, producer, &r), 0);
    uint32_t i = 0;
    uint32_t bad = 0;
    while (i < STREAM_BYTES) {
        uint8_t buf[17];
        size_t n = board_ring_get(&r, buf, sizeof buf);
        for (size_t k = 0; k < n; k++, i++) {
            bad += buf[k] != (uint8_t)(i * 7u + (i >> 8));
        }
    }
    pthread_join(t, NULL);
    assert_int_equal(bad, 0);
    assert_int_equal(board_ring_used(&r), 0);
}

/* The same stream taken by peek/skip (what the board's tx pump does), in uneven pieces. */
static void test_ring_concurrent_stream_by_peek_arrives_intact(void **unused)
{
    (void)unused;
    board_ring_t r;
    uint8_t store[64];
    assert_int_equal(board_ring_init(&r, store, 64), 0);
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, producer, &r), 0);
    uint32_t i = 0;
    uint32_t bad = 0;
    uint32_t piece = 0;
    while (i < STREAM_BYTES) {
        const uint8_t *p;
        size_t n = board_ring_peek(&r, &p);
        size_t take = n < (size_t)(1u + piece++ % 13u) ? n : (size_t)(1u + (piece - 1u) % 13u);
        for (size_t k = 0; k < take; k++, i++) {
            bad += p[k] != (uint8_t)(i * 7u + (i >> 8));
        }
        board_ring_skip(&r, take);
    }
    pthread_join(t, NULL);
    assert_int_equal(bad, 0);
    assert_int_equal(board_ring_used(&r), 0);
}

static uint32_t ticks_by_64_bits(uint32_t pulse_ns, uint32_t f_hz)
{
    return (uint32_t)(((uint64_t)pulse_ns * f_hz + 500000000u) / 1000000000u);
}

/* pwm_ticks gives the 64-bit formula's integer: every pulse up to 4 ms and at the rounding
 * edges, at the boards' timer clocks (84 MHz, the 16 MHz before the PLL) and clocks whose
 * fraction of 1e9 does not reduce (a prime, 1e9 - 1), at 0 and 1 Hz; pulses past p32_max and up
 * to UINT32_MAX; a clock change remakes the fraction. */
static void test_pwm_ticks_equal_the_64_bit_formula(void **unused)
{
    (void)unused;
    static const uint32_t clocks[] = {84000000u,  16000000u,   42000000u, 168000000u, 1000003u,
                                      999999999u, 4000000000u, 0u,        1u,         84000001u};
    pwm_ticks_t t = {0};
    uint32_t x = 12345u;
    for (unsigned c = 0; c < sizeof clocks / sizeof clocks[0]; ++c) {
        const uint32_t f = clocks[c];
        for (uint32_t p = 0; p <= 4000000u; ++p) {
            if (pwm_ticks(&t, f, p) != ticks_by_64_bits(p, f)) fail_msg("f %u pulse %u", f, p);
        }
        assert_int_equal(t.f_hz, f);
        for (unsigned i = 0; i < 200000u; ++i) {
            x = x * 1103515245u + 12345u;
            const uint32_t p = i < 64u ? UINT32_MAX - i : i % 2u ? x : t.p32_max + (x >> (i % 32u));
            if (pwm_ticks(&t, f, p) != ticks_by_64_bits(p, f)) fail_msg("f %u pulse %u", f, p);
        }
    }
    pwm_ticks_init(&t, 84000000u);
    assert_int_equal(t.num, 21);
    assert_int_equal(t.den, 250);
    assert_true(t.p32_max >= 204000000u); /* every servo pulse in 32 bits */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_ring_init_rejects_sizes_that_are_not_powers_of_two),
        cmocka_unit_test(test_ring_put_stops_when_full_and_get_when_empty),
        cmocka_unit_test(test_ring_keeps_order_across_index_wrap),
        cmocka_unit_test(test_ring_concurrent_stream_arrives_intact),
        cmocka_unit_test(test_ring_peek_gives_contiguous_runs_in_order),
        cmocka_unit_test(test_ring_concurrent_stream_by_peek_arrives_intact),
        cmocka_unit_test(test_pwm_ticks_equal_the_64_bit_formula),
    };
    return cmocka_run_group_tests_name("board_ring", tests, NULL, NULL);
}
