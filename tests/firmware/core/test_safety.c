/* Safety machine tests: exhaustive modes x conditions x events x arm guards, and named cases. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <cmocka.h>

#include "safety.h"

#define DEG (3.14159265358979f / 180.0f)
static const safety_params_t P = {13.0f * DEG, 15.0f * DEG, 0.04f, 0.005f, 28.0f * DEG,
                                  2.0f * DEG,  3,           100,   0.08f,  56.0f * DEG};

enum { G_OK, G_NO_GAINS, G_UNCOVERED, G_SERVO, G_ENC, G_COUNT };

static safety_in_t quiet_in(void)
{
    return (safety_in_t){.h_m = 0.0f,
                         .alpha_rad = 0.0f,
                         .enc_healthy = true,
                         .heartbeat = true,
                         .gains_valid = true,
                         .airspeed_covered = true,
                         .servo_neutral = true};
}

/* Puts state and input into the given condition; returns the condition bits it creates. */
static uint32_t make_condition(int reason, safety_state_t *s, safety_in_t *in)
{
    switch (reason) {
    case SAFETY_TRIP_STALL: in->alpha_rad = -15.5f * DEG; return 1u << SAFETY_TRIP_STALL;
    case SAFETY_TRIP_PLUNGE_TRAVEL: in->h_m = -0.036f; return 1u << SAFETY_TRIP_PLUNGE_TRAVEL;
    case SAFETY_TRIP_PITCH_TRAVEL:
        in->alpha_rad = 26.5f * DEG; /* also beyond stall */
        return (1u << SAFETY_TRIP_PITCH_TRAVEL) | (1u << SAFETY_TRIP_STALL);
    case SAFETY_TRIP_ENC_GLITCH:
        in->enc_glitch = true;
        in->enc_healthy = false;
        return 1u << SAFETY_TRIP_ENC_GLITCH;
    case SAFETY_TRIP_OVERRUN:
        s->overruns_since_arm = P.overrun_limit;
        in->missed_ticks = 1;
        return 1u << SAFETY_TRIP_OVERRUN;
    case SAFETY_TRIP_HEARTBEAT:
        s->ticks_since_heartbeat = P.heartbeat_timeout_ticks;
        in->heartbeat = false;
        return 1u << SAFETY_TRIP_HEARTBEAT;
    case SAFETY_TRIP_INVALID_CMD: in->invalid_cmd = true; return 1u << SAFETY_TRIP_INVALID_CMD;
    case SAFETY_TRIP_SENSOR_INCONSISTENT: in->sensor_inconsistent = true; return 1u << SAFETY_TRIP_SENSOR_INCONSISTENT;
    case SAFETY_TRIP_ESTIMATE_INVALID: in->estimate_invalid = true; return 1u << SAFETY_TRIP_ESTIMATE_INVALID;
    case SAFETY_TRIP_OBSERVER_DIVERGED: in->innov_rad = -60.0f * DEG; return 1u << SAFETY_TRIP_OBSERVER_DIVERGED;
    default: return 0;
    }
}

static void make_guard(int g, safety_in_t *in)
{
    switch (g) {
    case G_NO_GAINS:
        in->gains_valid = false;
        in->airspeed_covered = false;
        break;
    case G_UNCOVERED: in->airspeed_covered = false; break;
    case G_SERVO: in->servo_neutral = false; break;
    case G_ENC: in->enc_healthy = false; break;
    default: break;
    }
}

/* The rules of the spec, written independently of the tables in safety.c. */
static void expected(safety_mode_t mode, uint32_t cond, bool enc_healthy, int guard, safety_event_t ev,
                     safety_mode_t *next, safety_trip_t *trip)
{
    const uint32_t limits =
        (1u << SAFETY_TRIP_STALL) | (1u << SAFETY_TRIP_PLUNGE_TRAVEL) | (1u << SAFETY_TRIP_PITCH_TRAVEL);
    const uint32_t glitch = 1u << SAFETY_TRIP_ENC_GLITCH;
    uint32_t tripping = mode == SAFETY_ARMED ? cond : (mode == SAFETY_DISARMED ? (cond & glitch) : 0);
    *trip = SAFETY_TRIP_NONE;
    if (tripping) {
        for (int r = 1; r < SAFETY_TRIP_COUNT; r++)
            if (tripping & (1u << r)) {
                *trip = (safety_trip_t)r;
                break;
            }
        *next = SAFETY_FAULT;
        return;
    }
    bool clear_ok = enc_healthy && !(cond & (limits | glitch));
    *next = mode;
    if (ev == SAFETY_EV_ARM && mode == SAFETY_DISARMED && guard == G_OK && clear_ok) *next = SAFETY_ARMED;
    if (ev == SAFETY_EV_DISARM && mode == SAFETY_ARMED) *next = SAFETY_DISARMED;
    if (ev == SAFETY_EV_DISARM && mode == SAFETY_FAULT && clear_ok) *next = SAFETY_DISARMED;
    /* RESET: only clears a fault (like DISARM from FAULT); armed or disarmed it changes nothing */
    if (ev == SAFETY_EV_RESET && mode == SAFETY_FAULT && clear_ok) *next = SAFETY_DISARMED;
}

static void test_every_mode_condition_event_and_guard_gives_the_specified_transition(void **st)
{
    (void)st;
    int cases = 0;
    for (int m = 0; m < SAFETY_MODE_COUNT; m++)
        for (int r = 0; r < SAFETY_TRIP_COUNT; r++)
            for (int ev = 0; ev < SAFETY_EV_COUNT; ev++)
                for (int g = 0; g < G_COUNT; g++) {
                    safety_state_t s;
                    safety_init(&s);
                    s.mode = (safety_mode_t)m;
                    if (m == SAFETY_FAULT) s.trip = SAFETY_TRIP_OVERRUN;
                    safety_in_t in = quiet_in();
                    uint32_t cond = make_condition(r, &s, &in);
                    if (r != SAFETY_TRIP_NONE) assert_true(cond & (1u << r)); /* every reason is made */
                    make_guard(g, &in);
                    in.event = (safety_event_t)ev;
                    safety_mode_t want;
                    safety_trip_t want_trip;
                    expected((safety_mode_t)m, cond, in.enc_healthy, g, (safety_event_t)ev, &want, &want_trip);
                    safety_out_t o;
                    safety_step(&s, &P, &in, &o);
                    if (o.mode != want || o.tripped != want_trip || o.cond_mask != cond) {
                        fprintf(stderr, "mode=%s cond=%s event=%s guard=%d: got %s/%s want %s/%s mask %x/%x\n",
                                safety_mode_names[m], safety_trip_names[r], safety_event_names[ev], g,
                                safety_mode_names[o.mode], safety_trip_names[o.tripped], safety_mode_names[want],
                                safety_trip_names[want_trip], (unsigned)o.cond_mask, (unsigned)cond);
                        fail();
                    }
                    assert_int_equal(s.mode, want);
                    if (want == SAFETY_FAULT) assert_int_not_equal(s.trip, SAFETY_TRIP_NONE);
                    if (m == SAFETY_FAULT && want == SAFETY_FAULT) assert_int_equal(s.trip, SAFETY_TRIP_OVERRUN);
                    if (want != SAFETY_FAULT) assert_int_equal(s.trip, SAFETY_TRIP_NONE);
                    cases++;
                }
    assert_int_equal(cases, SAFETY_MODE_COUNT * SAFETY_TRIP_COUNT * SAFETY_EV_COUNT * G_COUNT);
}

static void test_boots_disarmed(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    assert_int_equal(s.mode, SAFETY_DISARMED);
    assert_int_equal(s.trip, SAFETY_TRIP_NONE);
}

static void arm(safety_state_t *s)
{
    safety_in_t in = quiet_in();
    in.event = SAFETY_EV_ARM;
    safety_out_t o;
    safety_step(s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_ARMED);
}

static void test_link_timeout_from_armed_trips_to_fault(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    arm(&s);
    safety_in_t in = quiet_in();
    in.heartbeat = false;
    safety_out_t o;
    for (uint32_t k = 0; k < P.heartbeat_timeout_ticks; k++) {
        safety_step(&s, &P, &in, &o);
        assert_int_equal(o.mode, SAFETY_ARMED);
    }
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_FAULT);
    assert_int_equal(s.trip, SAFETY_TRIP_HEARTBEAT);
}

static void test_link_silence_while_disarmed_does_not_trip(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    safety_in_t in = quiet_in();
    in.heartbeat = false;
    safety_out_t o;
    for (int k = 0; k < 1000; k++) safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_DISARMED);
    assert_true(o.cond_mask & (1u << SAFETY_TRIP_HEARTBEAT)); /* reported though */
}

static void test_overruns_trip_only_past_the_limit_and_count_from_arming(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    safety_in_t in = quiet_in();
    in.missed_ticks = 1;
    safety_out_t o;
    for (int k = 0; k < 10; k++) safety_step(&s, &P, &in, &o); /* disarmed: counted only */
    assert_int_equal(o.mode, SAFETY_DISARMED);
    assert_int_equal(s.overruns_total, 10);
    arm(&s);
    for (uint32_t k = 0; k < P.overrun_limit; k++) {
        safety_step(&s, &P, &in, &o);
        assert_int_equal(o.mode, SAFETY_ARMED);
    }
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_FAULT);
    assert_int_equal(s.trip, SAFETY_TRIP_OVERRUN);
}

/* F4: an overrun counts the periods it lost. One tick limit periods late is still within the
 * limit; one more lost period trips; a tick 50 periods late trips at once; counts saturate. */
static void test_overruns_count_lost_periods(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    arm(&s);
    safety_in_t in = quiet_in();
    safety_out_t o;
    in.missed_ticks = P.overrun_limit;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_ARMED);
    assert_int_equal(s.overruns_since_arm, P.overrun_limit);
    in.missed_ticks = 0;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_ARMED);
    in.missed_ticks = 1;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_FAULT);
    assert_int_equal(s.trip, SAFETY_TRIP_OVERRUN);

    safety_init(&s);
    arm(&s);
    in.missed_ticks = 50;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_FAULT);
    assert_int_equal(s.trip, SAFETY_TRIP_OVERRUN);
    assert_int_equal(s.overruns_total, 50);

    in.missed_ticks = UINT32_MAX - 10;
    safety_step(&s, &P, &in, &o);
    safety_step(&s, &P, &in, &o);
    assert_int_equal(s.overruns_total, UINT32_MAX);
    assert_int_equal(s.overruns_since_arm, UINT32_MAX);
}

static void test_fault_is_latched_until_disarm_after_condition_is_gone(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    arm(&s);
    safety_in_t in = quiet_in();
    in.alpha_rad = 14.0f * DEG;
    safety_out_t o;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(s.trip, SAFETY_TRIP_STALL);
    in = quiet_in();
    in.alpha_rad = 14.0f * DEG;
    in.event = SAFETY_EV_DISARM;
    safety_step(&s, &P, &in, &o); /* still stalled: stays in fault */
    assert_int_equal(o.mode, SAFETY_FAULT);
    assert_int_equal(o.refusal, SAFETY_REFUSE_LIMIT_EXCEEDED);
    in = quiet_in();
    safety_step(&s, &P, &in, &o); /* condition gone, no command: still latched */
    assert_int_equal(o.mode, SAFETY_FAULT);
    in.event = SAFETY_EV_ARM;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.refusal, SAFETY_REFUSE_IN_FAULT);
    in.event = SAFETY_EV_DISARM;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_DISARMED);
    assert_int_equal(s.trip, SAFETY_TRIP_NONE);
    assert_int_equal(s.trips_total, 1);
}

static void test_arm_refusals_name_the_reason(void **st)
{
    (void)st;
    const struct {
        int g;
        safety_refusal_t r;
    } cases[] = {
        {G_NO_GAINS, SAFETY_REFUSE_NO_GAINS},
        {G_UNCOVERED, SAFETY_REFUSE_AIRSPEED_UNCOVERED},
        {G_SERVO, SAFETY_REFUSE_SERVO_NOT_NEUTRAL},
        {G_ENC, SAFETY_REFUSE_ENC_UNHEALTHY},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        safety_state_t s;
        safety_init(&s);
        safety_in_t in = quiet_in();
        make_guard(cases[i].g, &in);
        in.event = SAFETY_EV_ARM;
        safety_out_t o;
        safety_step(&s, &P, &in, &o);
        assert_int_equal(o.mode, SAFETY_DISARMED);
        assert_false(o.event_accepted);
        assert_int_equal(o.refusal, cases[i].r);
    }
}

static void test_nan_attitude_counts_as_limit_exceeded(void **st)
{
    (void)st;
    safety_state_t s;
    safety_init(&s);
    arm(&s);
    safety_in_t in = quiet_in();
    in.alpha_rad = NAN;
    safety_out_t o;
    safety_step(&s, &P, &in, &o);
    assert_int_equal(o.mode, SAFETY_FAULT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_every_mode_condition_event_and_guard_gives_the_specified_transition),
        cmocka_unit_test(test_boots_disarmed),
        cmocka_unit_test(test_link_timeout_from_armed_trips_to_fault),
        cmocka_unit_test(test_link_silence_while_disarmed_does_not_trip),
        cmocka_unit_test(test_overruns_trip_only_past_the_limit_and_count_from_arming),
        cmocka_unit_test(test_overruns_count_lost_periods),
        cmocka_unit_test(test_fault_is_latched_until_disarm_after_condition_is_gone),
        cmocka_unit_test(test_arm_refusals_name_the_reason),
        cmocka_unit_test(test_nan_attitude_counts_as_limit_exceeded),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
