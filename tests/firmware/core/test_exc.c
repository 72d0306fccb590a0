/* Excitation tests: step, chirp, PRBS shape and determinism, config validation. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <cmocka.h>

#include "exc.h"

static const exc_params_t P = {1000.0f, 0.2f};

static void test_step_holds_amplitude_for_duration_then_stops(void **st)
{
    (void)st;
    exc_state_t s;
    exc_init(&s);
    exc_config_t c = {.kind = EXC_STEP, .amplitude_rad = 0.05f, .duration_ticks = 3};
    assert_int_equal(exc_start(&s, &P, &c), 0);
    for (int k = 0; k < 3; k++) assert_float_equal(exc_step(&s, &P), 0.05f, 0.0f);
    assert_float_equal(exc_step(&s, &P), 0.0f, 0.0f);
    assert_false(s.active);
}

static void test_chirp_starts_at_zero_and_sweeps_frequency(void **st)
{
    (void)st;
    exc_state_t s;
    exc_init(&s);
    exc_config_t c = {.kind = EXC_CHIRP, .amplitude_rad = 0.1f, .duration_ticks = 2000, .f0_hz = 1.0f, .f1_hz = 20.0f};
    assert_int_equal(exc_start(&s, &P, &c), 0);
    int zc_first = 0, zc_last = 0;
    float prev = exc_step(&s, &P);
    assert_float_equal(prev, 0.0f, 1e-6f);
    for (int k = 1; k < 2000; k++) {
        float v = exc_step(&s, &P);
        assert_true(fabsf(v) <= 0.1f + 1e-6f);
        if ((v > 0.0f) != (prev > 0.0f)) {
            if (k < 500) zc_first++;
            if (k >= 1500) zc_last++;
        }
        prev = v;
    }
    /* instantaneous frequency 1 -> 20 Hz: many more crossings in the last quarter */
    assert_true(zc_last > 3 * zc_first);
}

static void test_prbs_is_deterministic_and_two_level(void **st)
{
    (void)st;
    exc_state_t a, b;
    exc_init(&a);
    exc_init(&b);
    exc_config_t c = {
        .kind = EXC_PRBS, .amplitude_rad = 0.02f, .duration_ticks = 5000, .prbs_seed = 0xACE1u, .prbs_bit_ticks = 4};
    exc_start(&a, &P, &c);
    exc_start(&b, &P, &c);
    int pos = 0;
    for (int k = 0; k < 5000; k++) {
        float va = exc_step(&a, &P), vb = exc_step(&b, &P);
        assert_float_equal(va, vb, 0.0f);
        assert_true(va == 0.02f || va == -0.02f);
        if (k % 4 != 0) assert_float_equal(va, vb, 0.0f);
        pos += va > 0.0f;
    }
    assert_in_range(pos, 2000, 3000); /* balanced */
}

static void test_lfsr_is_maximal_length(void **st)
{
    (void)st;
    exc_state_t s;
    exc_init(&s);
    exc_config_t c = {
        .kind = EXC_PRBS, .amplitude_rad = 0.01f, .duration_ticks = 200000, .prbs_seed = 1, .prbs_bit_ticks = 1};
    exc_start(&s, &P, &c);
    exc_step(&s, &P);
    uint32_t period = 0;
    do {
        exc_step(&s, &P);
        period++;
    } while (s.lfsr != 1 && period < 70000);
    assert_int_equal(period, 65535);
}

static void test_invalid_configs_are_rejected(void **st)
{
    (void)st;
    exc_state_t s;
    exc_init(&s);
    exc_config_t bad[] = {
        {.kind = EXC_NONE, .amplitude_rad = 0.01f, .duration_ticks = 10},
        {.kind = EXC_STEP, .amplitude_rad = 0.5f, .duration_ticks = 10},
        {.kind = EXC_STEP, .amplitude_rad = NAN, .duration_ticks = 10},
        {.kind = EXC_STEP, .amplitude_rad = 0.01f, .duration_ticks = 0},
        {.kind = EXC_CHIRP, .amplitude_rad = 0.01f, .duration_ticks = 10, .f0_hz = 1.0f, .f1_hz = 600.0f},
        {.kind = EXC_PRBS, .amplitude_rad = 0.01f, .duration_ticks = 10, .prbs_seed = 0, .prbs_bit_ticks = 1},
        {.kind = EXC_COUNT, .amplitude_rad = 0.01f, .duration_ticks = 10},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_int_equal(exc_start(&s, &P, &bad[i]), -1);
        assert_false(s.active);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_step_holds_amplitude_for_duration_then_stops),
        cmocka_unit_test(test_chirp_starts_at_zero_and_sweeps_frequency),
        cmocka_unit_test(test_prbs_is_deterministic_and_two_level),
        cmocka_unit_test(test_lfsr_is_maximal_length),
        cmocka_unit_test(test_invalid_configs_are_rejected),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
