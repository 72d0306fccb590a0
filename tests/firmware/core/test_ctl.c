/* Feedback and scheduling tests: entry selection and bump-free blending. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <cmocka.h>

#include "core_test_util.h"
#include "ctl.h"

static gains_set_t S;

static void test_entry_follows_airspeed_and_uncovered_gives_none(void **st)
{
    (void)st;
    tu_set(&S, 2);
    ctl_params_t p = {10};
    ctl_state_t c;
    ctl_init(&c);
    assert_int_equal(ctl_select(&c, &p, &S, 12.0f), 0);
    assert_int_equal(c.blend_left, 0); /* from none: no blend */
    assert_int_equal(ctl_select(&c, &p, &S, 17.0f), 1);
    assert_int_equal(ctl_select(&c, &p, &S, 25.0f), -1);
    obs_state_t o;
    obs_init(&o);
    ctl_out_t out;
    assert_int_equal(ctl_step(&c, &p, &S, &o, &out), -1);
    assert_float_equal(out.u_rad, 0.0f, 0.0f);
}

static void test_switch_blends_u_linearly_without_a_step(void **st)
{
    (void)st;
    tu_set(&S, 2); /* entry 1 has twice the gain of entry 0 */
    ctl_params_t p = {10};
    ctl_state_t c;
    ctl_init(&c);
    obs_state_t o;
    obs_init(&o);
    o.xhat[0] = 0.01f;
    o.xhat[1] = -0.02f;
    ctl_out_t out;
    ctl_select(&c, &p, &S, 12.0f);
    ctl_step(&c, &p, &S, &o, &out);
    float u0 = out.u_rad, u1 = ctl_feedback_rad(&S.entry[1], &o);
    assert_float_not_equal(u0, u1, 1e-6f);
    ctl_select(&c, &p, &S, 16.0f);
    float prev = u0;
    for (int k = 0; k < 10; k++) {
        ctl_step(&c, &p, &S, &o, &out);
        float w = (float)k / 10.0f;
        assert_float_equal(out.u_rad, (1 - w) * u0 + w * u1, 1e-7f);
        assert_true(fabsf(out.u_rad - prev) <= fabsf(u1 - u0) / 10.0f + 1e-7f);
        prev = out.u_rad;
    }
    ctl_step(&c, &p, &S, &o, &out);
    assert_float_equal(out.u_rad, u1, 0.0f);
    assert_float_equal(out.blend_w, 1.0f, 0.0f);
}

static void test_zero_blend_ticks_switches_at_once(void **st)
{
    (void)st;
    tu_set(&S, 2);
    ctl_params_t p = {0};
    ctl_state_t c;
    ctl_init(&c);
    obs_state_t o;
    obs_init(&o);
    o.xhat[0] = 0.01f;
    ctl_out_t out;
    ctl_select(&c, &p, &S, 12.0f);
    ctl_select(&c, &p, &S, 16.0f);
    ctl_step(&c, &p, &S, &o, &out);
    assert_float_equal(out.u_rad, ctl_feedback_rad(&S.entry[1], &o), 0.0f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_entry_follows_airspeed_and_uncovered_gives_none),
        cmocka_unit_test(test_switch_blends_u_linearly_without_a_step),
        cmocka_unit_test(test_zero_blend_ticks_switches_at_once),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
