/* Encoder decoding tests: wrap, zero at init, scaling, glitch rejection and health. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include "enc.h"

static const enc_params_t P = {1.0e-5f, 6.28318530717959f / 10000.0f, {1000, 100}, 5};

static enc_out_t step(enc_state_t *s, uint16_t a, uint16_t b)
{
    enc_in_t in = {{a, b}};
    enc_out_t o;
    enc_step(s, &P, &in, &o);
    return o;
}

static void test_counts_are_zero_at_init_whatever_the_raw_value(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{12345, 65000}};
    enc_init(&s, &first);
    enc_out_t o = step(&s, 12345, 65000);
    assert_int_equal(o.counts[0], 0);
    assert_int_equal(o.counts[1], 0);
    assert_float_equal(o.h_m, 0.0f, 0.0f);
}

static void test_unwrap_across_16_bit_wrap_both_directions(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{65530, 3}};
    enc_init(&s, &first);
    enc_out_t o = step(&s, 4, 65533); /* +10 through the top, -6 through zero */
    assert_int_equal(o.counts[ENC_PLUNGE], 10);
    assert_int_equal(o.counts[ENC_PITCH], -6);
    for (int k = 0; k < 200; k++) o = step(&s, (uint16_t)(4 + 500 * (k + 1)), 65533);
    assert_int_equal(o.counts[ENC_PLUNGE], 10 + 200 * 500); /* beyond the 16-bit range */
}

static void test_si_scaling_uses_params(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{0, 0}};
    enc_init(&s, &first);
    enc_out_t o = step(&s, 400, 25); /* 4 mm, 1/400 rev */
    assert_float_equal(o.h_m, 0.004f, 1e-7f);
    assert_float_equal(o.alpha_rad, 6.28318530717959f / 400.0f, 1e-6f);
}

static void test_single_bad_read_is_rejected_and_recovers(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{100, 100}};
    enc_init(&s, &first);
    step(&s, 110, 100);
    enc_out_t o = step(&s, 30000, 100);
    assert_true(o.glitch);
    assert_int_equal(o.counts[ENC_PLUNGE], 10); /* held */
    o = step(&s, 112, 100);
    assert_false(o.glitch);
    assert_int_equal(o.counts[ENC_PLUNGE], 12);
    assert_int_equal(s.glitch_total, 1);
}

static void test_pitch_jump_above_threshold_glitches_and_below_does_not(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{0, 0}};
    enc_init(&s, &first);
    assert_false(step(&s, 0, 100).glitch); /* exactly the threshold is possible */
    assert_true(step(&s, 0, 201).glitch);  /* 101 from the last accepted */
}

static void test_health_needs_glitch_free_ticks(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{0, 0}};
    enc_init(&s, &first);
    assert_true(enc_healthy(&s, &P));
    step(&s, 20000, 0);
    assert_false(enc_healthy(&s, &P));
    for (int k = 0; k < 4; k++) step(&s, 0, 0);
    assert_false(enc_healthy(&s, &P));
    step(&s, 0, 0);
    assert_true(enc_healthy(&s, &P));
}

static void test_lasting_offset_keeps_glitching(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{0, 0}};
    enc_init(&s, &first);
    for (int k = 0; k < 10; k++) assert_true(step(&s, 5000, 0).glitch);
    assert_false(enc_healthy(&s, &P));
}

/* The int32 count accumulator saturated instead of overflowing (UB) after 2^31
 * counts of an encoder that keeps turning one way. */
static void test_count_accumulator_saturates_instead_of_overflowing(void **st)
{
    (void)st;
    enc_state_t s;
    enc_in_t first = {{0, 0}};
    enc_init(&s, &first);
    s.counts[ENC_PLUNGE] = INT32_MAX - 500;
    s.counts[ENC_PITCH] = INT32_MIN + 50;
    uint16_t raw_h = 0, raw_a = 0;
    for (int k = 0; k < 4; k++) {
        raw_h = (uint16_t)(raw_h + 900u); /* below the 1000-count glitch threshold */
        raw_a = (uint16_t)(raw_a - 90u);
        enc_out_t o = step(&s, raw_h, raw_a);
        assert_false(o.glitch);
    }
    assert_int_equal(s.counts[ENC_PLUNGE], INT32_MAX);
    assert_int_equal(s.counts[ENC_PITCH], INT32_MIN);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_counts_are_zero_at_init_whatever_the_raw_value),
        cmocka_unit_test(test_unwrap_across_16_bit_wrap_both_directions),
        cmocka_unit_test(test_si_scaling_uses_params),
        cmocka_unit_test(test_single_bad_read_is_rejected_and_recovers),
        cmocka_unit_test(test_pitch_jump_above_threshold_glitches_and_below_does_not),
        cmocka_unit_test(test_health_needs_glitch_free_ticks),
        cmocka_unit_test(test_lasting_offset_keeps_glitching),
        cmocka_unit_test(test_count_accumulator_saturates_instead_of_overflowing),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
