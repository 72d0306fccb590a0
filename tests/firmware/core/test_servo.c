/* Servo shaping tests: clamp, rate limit, quantisation, pulse calibration. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <cmocka.h>

#include "servo.h"

#define DEG (3.14159265358979f / 180.0f)
/* quanta not derived (0, 0): servo_step derives them per step; servo_params_derive tested below */
static const servo_params_t P = {32.0f * DEG, 4.75f, 0.016f * DEG, 1000.0f, 1500.0f, 10.0f, 0, 0};

static servo_out_t run(servo_state_t *s, float req, int ticks)
{
    servo_out_t o;
    servo_in_t in = {req};
    for (int k = 0; k < ticks; k++) servo_step(s, &P, &in, &o);
    return o;
}

static void test_neutral_pulse_is_calibration_neutral(void **st)
{
    (void)st;
    servo_state_t s;
    servo_init(&s);
    servo_out_t o = run(&s, 0.0f, 1);
    assert_float_equal(o.pulse_us, 1500.0f, 1e-4f);
    assert_true(servo_at_neutral(&s));
}

static void test_rate_limit_moves_17_quanta_per_tick_at_1khz(void **st)
{
    (void)st;
    /* 4.75 rad/s / 1000 Hz = 0.272 deg = 17.01 quanta of 0.016 deg */
    servo_state_t s;
    servo_init(&s);
    servo_out_t o = run(&s, 10.0f * DEG, 1);
    assert_true(o.rate_limited);
    assert_int_equal(s.beta_quanta, 17);
    assert_true(fabsf(o.beta_rad) <= 4.75f / 1000.0f);
}

static void test_clamp_at_travel_after_slewing(void **st)
{
    (void)st;
    servo_state_t s;
    servo_init(&s);
    servo_out_t o = run(&s, 40.0f * DEG, 200);
    assert_true(o.clamped);
    assert_int_equal(s.beta_quanta, 2000); /* 32 / 0.016 */
    assert_float_equal(o.pulse_us, 1500.0f + 320.0f, 0.05f);
    o = run(&s, -40.0f * DEG, 400);
    assert_int_equal(s.beta_quanta, -2000);
    assert_float_equal(o.pulse_us, 1500.0f - 320.0f, 0.05f);
}

static void test_output_is_a_whole_number_of_quanta(void **st)
{
    (void)st;
    servo_state_t s;
    servo_init(&s);
    servo_out_t o = run(&s, 0.1005f * DEG, 5); /* 6.28 quanta -> 6 */
    assert_int_equal(s.beta_quanta, 6);
    assert_float_equal(o.beta_rad, 6.0f * 0.016f * DEG, 1e-9f);
    assert_float_equal(o.pulse_us, 1500.0f + 10.0f * 0.096f, 1e-3f);
}

static void test_nonfinite_request_goes_to_neutral(void **st)
{
    (void)st;
    servo_state_t s;
    servo_init(&s);
    run(&s, 1.0f * DEG, 10);
    servo_in_t in = {NAN};
    servo_out_t o;
    assert_int_equal(servo_step(&s, &P, &in, &o), -1);
    assert_true(s.beta_quanta < 63);
    for (int k = 0; k < 10; k++) servo_step(&s, &P, &in, &o);
    assert_true(servo_at_neutral(&s));
}

/* The quanta derived at load time are the ones servo_step derives per step without them, and
 * the two give the same output sequence. */
static void test_derived_quanta_match_the_per_step_ones(void **st)
{
    (void)st;
    servo_params_t d = P;
    servo_params_derive(&d);
    assert_int_equal(d.max_quanta, 2000);
    assert_int_equal(d.step_quanta, 17);
    servo_params_t slow = P; /* 1 deg/s at 1 kHz: less than a quantum per tick, so 1 */
    slow.rate_limit_rad_s = 1.0f * DEG;
    servo_params_derive(&slow);
    assert_int_equal(slow.step_quanta, 1);
    servo_state_t a, b;
    servo_init(&a);
    servo_init(&b);
    const float reqs[] = {10.0f * DEG, 40.0f * DEG, -40.0f * DEG, 0.3f * DEG, NAN, -0.008f * DEG, 0.0f};
    for (size_t k = 0; k < sizeof reqs / sizeof reqs[0]; k++) {
        for (int t = 0; t < 150; t++) {
            servo_in_t in = {reqs[k]};
            servo_out_t oa, ob;
            int ra = servo_step(&a, &P, &in, &oa), rb = servo_step(&b, &d, &in, &ob);
            assert_int_equal(ra, rb);
            assert_int_equal(a.beta_quanta, b.beta_quanta);
            assert_true(oa.beta_rad == ob.beta_rad && oa.pulse_us == ob.pulse_us);
            assert_int_equal(oa.clamped, ob.clamped);
            assert_int_equal(oa.rate_limited, ob.rate_limited);
        }
    }
    assert_int_equal(a.beta_quanta, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_derived_quanta_match_the_per_step_ones),
        cmocka_unit_test(test_neutral_pulse_is_calibration_neutral),
        cmocka_unit_test(test_rate_limit_moves_17_quanta_per_tick_at_1khz),
        cmocka_unit_test(test_clamp_at_travel_after_slewing),
        cmocka_unit_test(test_output_is_a_whole_number_of_quanta),
        cmocka_unit_test(test_nonfinite_request_goes_to_neutral),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
