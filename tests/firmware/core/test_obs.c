/* Observer tests, built against the float build (test_obs) and the fixed build (test_obs_fixed). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>
#include <cmocka.h>

#include "core_test_util.h"
#include "ctl.h"
#include "obs.h"

#ifdef CORE_TEST_FIXED
#define TOL 1e-5f
#define BUILD "fixed"
#else
#define TOL 1e-6f
#define BUILD "float"
#endif

static void test_library_is_the_expected_numeric_build(void **st)
{
    (void)st;
    assert_string_equal(obs_numeric_build(), BUILD);
}

static void test_zero_input_keeps_zero_estimate(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    obs_state_t s;
    obs_init(&s);
    const float y[2] = {0.0f, 0.0f};
    for (int k = 0; k < 100; k++) obs_step(&s, &e, y, 0.0f);
    assert_float_equal(s.xhat[0], 0.0f, 0.0f);
    assert_float_equal(s.xhat[1], 0.0f, 0.0f);
}

static void test_one_step_matches_hand_computed_predictor(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    obs_state_t s;
    obs_init(&s);
    const float y[2] = {0.01f, -0.02f};
    obs_step(&s, &e, y, 0.1f);
    /* x^ = 0: x^+ = Gamma u + L y */
    assert_float_equal(s.xhat[0], 0.001f * 0.1f + 0.3f * 0.01f, TOL);
    assert_float_equal(s.xhat[1], 0.05f * 0.1f + 0.3f * -0.02f, TOL);
    assert_float_equal(s.innov[0], 0.01f, TOL);
    obs_step(&s, &e, y, 0.0f);
    float x0 = 0.001f * 0.1f + 0.003f, x1 = 0.005f - 0.006f;
    float e0 = 0.01f - x0, e1 = -0.02f - x1;
    assert_float_equal(s.xhat[0], 0.99f * x0 + 0.01f * x1 + 0.3f * e0, TOL);
    assert_float_equal(s.xhat[1], -0.02f * x0 + 0.98f * x1 + 0.3f * e1, TOL);
    /* u = -K x^ */
    float u = ctl_feedback_rad(&e, &s);
    assert_float_equal(u, -(0.5f * s.xhat[0] + 0.2f * s.xhat[1]), 2e-6f);
}

static void test_estimate_converges_to_constant_measurement_fixed_point(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    obs_state_t s;
    obs_init(&s);
    const float y[2] = {0.003f, 0.001f};
    for (int k = 0; k < 3000; k++) obs_step(&s, &e, y, 0.0f);
    /* steady state: x = Phi x + L (y - x)  =>  (I - Phi + L) x = L y */
    float a = 1.0f - 0.99f + 0.3f, b = -0.01f, c = 0.02f, d = 1.0f - 0.98f + 0.3f;
    float det = a * d - b * c;
    float x0 = (d * 0.3f * y[0] - b * 0.3f * y[1]) / det;
    float x1 = (-c * 0.3f * y[0] + a * 0.3f * y[1]) / det;
    assert_float_equal(s.xhat[0], x0, 1e-5f);
    assert_float_equal(s.xhat[1], x1, 1e-5f);
}

static void test_bad_size_is_refused(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    e.n_states = 0;
    obs_state_t s;
    obs_init(&s);
    const float y[2] = {0.0f, 0.0f};
    assert_int_equal(obs_step(&s, &e, y, 0.0f), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_library_is_the_expected_numeric_build),
        cmocka_unit_test(test_zero_input_keeps_zero_estimate),
        cmocka_unit_test(test_one_step_matches_hand_computed_predictor),
        cmocka_unit_test(test_estimate_converges_to_constant_measurement_fixed_point),
        cmocka_unit_test(test_bad_size_is_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
