/* Innovation monitor tests: both halves of the rule, persistence, reset, bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <string.h>
#include <cmocka.h>

#include "innov.h"

static const innov_params_t P = {{8.0f, 4.0f}, 1.0f / 64.0f, 100, 25, 200, 50};

/* One quiet tick at counts next to run()'s start: both counters then count as alive. */
static void prime(innov_state_t *s)
{
    innov_in_t in = {{0.0f, 0.0f}, {999, -51}};
    innov_out_t o;
    assert_int_equal(innov_step(s, &P, &in, &o), 0);
}

/* Steps n ticks; counts advance by dc per tick, turning back every `half` ticks (0: one way,
 * as a hand takes the wing somewhere); returns the first tick (1-based) flagged, 0 none. */
static uint32_t run_swing(innov_state_t *s, uint32_t n, float eh, float ea, int32_t dch, int32_t dca, uint32_t half)
{
    innov_in_t in = {{eh, ea}, {1000, -50}};
    for (uint32_t k = 1; k <= n; k++) {
        innov_out_t o;
        int32_t sign = (half && ((k - 1) / half) % 2) ? -1 : 1;
        in.counts[0] += sign * dch;
        in.counts[1] += sign * dca;
        assert_int_equal(innov_step(s, &P, &in, &o), 0);
        if (o.inconsistent) return k;
    }
    return 0;
}

/* The moving counters swing as a free wing does: back and forth every 20 ticks (a 25 Hz
 * triangle of 20 counts at 1 count a tick: it reverses by its threshold within 8 ticks). */
static uint32_t run(innov_state_t *s, uint32_t n, float eh, float ea, int32_t dch, int32_t dca)
{
    return run_swing(s, n, eh, ea, dch, dca, 20);
}

static void test_large_innovation_with_a_stopped_counter_flags_after_filter_and_persistence(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    /* |e_h| = 16 counts: the filter crosses 8 after ln(2)*64 ~ 44.4 ticks -> tick 45; then
     * 100 ticks of persistence: first flag at tick 144 (run_ticks counts from 45) */
    uint32_t k = run(&s, 1000, 16.0f, 0.0f, 1, 0);
    assert_int_equal(k, 144);
}

static void test_large_innovation_with_moving_counters_never_flags(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    assert_int_equal(run(&s, 5000, 50.0f, 20.0f, 3, -1), 0); /* model mismatch, sensors alive */
}

static void test_both_counters_stopped_is_a_held_wing_and_never_flags(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    assert_int_equal(run(&s, 5000, 70.0f, 5.0f, 0, 0), 0); /* hand on the wing while armed */
}

static void test_release_from_the_hand_restarts_the_persistence(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    assert_int_equal(run(&s, 1000, 70.0f, 0.0f, 0, 0), 0); /* held: both still, large |e_h| */
    /* released: plunge moves at once, the pitch count stays for a while */
    assert_int_equal(run(&s, 1, 70.0f, 0.0f, 5, 0), 0);
    assert_int_equal(run(&s, 98, 70.0f, 0.0f, 5, 0), 0);
    /* 100 ticks of run since the plunge moved thresh_counts (8) from where the hand held it:
     * the second tick of the second run (1000 + 2 * 5 against the held 1000) */
    assert_int_equal(run(&s, 10, 70.0f, 0.0f, 5, 0), 3);
}

static void test_a_counter_dead_since_arming_flags_once_the_other_moves(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s); /* no prime: the pitch count stays at its first value (a dead encoder) */
    assert_true(run(&s, 5000, 70.0f, 0.0f, 1, 0) > 0);
}

static void test_stopped_counters_with_small_innovation_never_flag(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    /* wing at rest: both counters still, innovation just below the thresholds */
    assert_int_equal(run(&s, 5000, 7.9f, -3.9f, 1, 0), 0);
    assert_int_equal(run(&s, 5000, 7.9f, -3.9f, 0, 1), 0);
}

static void test_pitch_channel_threshold_alone_is_enough(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    uint32_t k = run(&s, 1000, 0.0f, -40.0f, 0, 1); /* pitch innovation, plunge counter stopped */
    assert_true(k > 100 && k < 120);
}

static void test_an_innovation_dip_restarts_the_persistence(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    /* over from tick ~45: 56 ticks at the end, filter ~12.6; the dip takes ~29 ticks to bring
     * it under 8 (85 < 100), then the run resets */
    assert_int_equal(run(&s, 100, 16.0f, 0.0f, 1, 0), 0);
    assert_int_equal(run(&s, 200, 0.0f, 0.0f, 1, 0), 0);
    uint32_t k = run(&s, 1000, 16.0f, 0.0f, 1, 0);
    assert_true(k >= 100);
}

static void test_a_counter_that_moves_once_restarts_its_idle_count(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    assert_int_equal(run(&s, 143, 16.0f, 0.0f, 1, 0), 0);
    innov_in_t in = {{16.0f, 0.0f}, {5000, -50}};
    innov_out_t o;
    assert_int_equal(innov_step(&s, &P, &in, &o), 0); /* tick 144: plunge moved, pitch idle */
    assert_true(o.inconsistent);
    assert_true(o.ratio[0] > 1.0f);
    in.counts[1] = 7; /* the pitch counter moves once: its idle count restarts from 0 */
    for (int k = 0; k <= 100; k++) {
        in.counts[0] += 1;
        assert_int_equal(innov_step(&s, &P, &in, &o), 0);
        assert_int_equal(o.inconsistent, k == 100);
    }
}

static void test_non_finite_innovation_counts_as_over(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    /* over from the first tick; the counters' idle count starts at the second (the first only
     * primes last_counts), so 100 idle ticks at tick 101 (the other counter moves 1 count a
     * tick: it covers its threshold within the 25-tick window every few ticks) */
    assert_int_equal(run(&s, 1000, NAN, 0.0f, 1, 0), 101);
    innov_init(&s);
    prime(&s);
    assert_int_equal(run(&s, 1000, 0.0f, INFINITY, 0, 1), 101);
}

static void test_a_hand_sliding_one_axis_while_the_other_stays_still_never_flags(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    /* plunge pulled one way for 1 s (a hand's ramp) with the pitch count still and a large
     * innovation: the counts and innovation of a dead pitch encoder, but no swing */
    assert_int_equal(run_swing(&s, 1000, 70.0f, 2.0f, 1, 0, 0), 0);
    /* the pitch creeping one way under a still plunge count (a hand holding the pitch target) */
    innov_init(&s);
    prime(&s);
    assert_int_equal(run_swing(&s, 1000, 20.0f, 1.0f, 0, 1, 0), 0);
}

/* Steps the plunge count from h by dh per tick for n ticks (pitch count still, |e_h| 70):
 * returns the first tick flagged, 0 none; h is left at the last count. */
static uint32_t slide(innov_state_t *s, int32_t *h, int32_t dh, uint32_t n)
{
    for (uint32_t k = 1; k <= n; k++) {
        *h += dh;
        innov_in_t in = {{70.0f, 2.0f}, {*h, -50}};
        innov_out_t o;
        assert_int_equal(innov_step(s, &P, &in, &o), 0);
        if (o.inconsistent) return k;
    }
    return 0;
}

static void test_the_same_slide_flags_once_the_moving_count_swings_back(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    int32_t h = 1000;
    assert_int_equal(slide(&s, &h, 1, 500), 0);
    /* the plunge turns back (a free wing's swing): the reversal is thresh_counts (8) back from
     * the furthest count, on the 8th tick, and the swing counts once its episode is
     * swing_min_ticks (50) old; every other condition has held since long before */
    assert_int_equal(slide(&s, &h, -1, 100), 8 + 50);
    /* a reversal counts for reverse_ticks (200): a swing, then one way for good */
    innov_init(&s);
    prime(&s);
    h = 1000;
    assert_int_equal(slide(&s, &h, 1, 20), 0);
    assert_int_equal(slide(&s, &h, -1, 10), 0); /* reversed on its 8th tick, before the filter */
    /* from the reversal the rule could fire once persistence is reached (tick ~145 from the
     * start); it does while the swing is fresh, and would not 200 ticks after it */
    uint32_t k = slide(&s, &h, -1, 1000);
    assert_true(k > 0 && k <= 200 - 2);
    innov_init(&s);
    prime(&s);
    h = 1000;
    assert_int_equal(slide(&s, &h, 1, 20), 0);
    assert_int_equal(slide(&s, &h, -1, 10), 0);
    innov_in_t in = {{0.0f, 0.0f}, {h, -50}};
    innov_out_t o;
    for (int j = 0; j < 300; j++) assert_int_equal(innov_step(&s, &P, &in, &o), 0); /* at rest */
    assert_int_equal(slide(&s, &h, -1, 1000), 0); /* one way since: no swing in the last 0.2 s */
}

static void test_bad_params_are_refused(void **st)
{
    (void)st;
    innov_state_t s;
    innov_init(&s);
    prime(&s);
    innov_in_t in = {{100.0f, 100.0f}, {0, 0}};
    innov_out_t o;
    innov_params_t p = P;
    p.filter_gain = 0.0f;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(innov_params_valid(&p));
    p = P;
    p.filter_gain = NAN;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(innov_params_valid(&p));
    p = P;
    p.move_ticks = 0;
    assert_false(innov_params_valid(&p));
    p = P;
    p.filter_gain = 1.5f;
    assert_false(innov_params_valid(&p));
    assert_true(innov_params_valid(&P));
    p = P;
    p.persist_ticks = 0;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(innov_params_valid(&p));
    p = P;
    p.reverse_ticks = 0;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(innov_params_valid(&p));
    p = P;
    p.thresh_counts[1] = -1.0f;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(innov_params_valid(&p));
    assert_false(o.inconsistent);
    assert_int_equal(s.run_ticks, 0);
}

/* innov_update (the app's tick: params checked where they were made) is innov_step without the
 * check: the same state and output every tick of a swing with a dead pitch counter. */
static void test_update_is_the_step_without_the_params_check(void **st)
{
    (void)st;
    innov_state_t a, b;
    memset(&a, 0, sizeof a); /* the padding too: the states are compared as bytes */
    memset(&b, 0, sizeof b);
    innov_init(&a);
    innov_init(&b);
    innov_in_t in = {{40.0f, 2.0f}, {1000, -50}};
    int flagged = 0;
    for (uint32_t k = 1; k <= 600; k++) {
        innov_out_t oa, ob;
        in.counts[0] += ((k - 1) / 20) % 2 ? -1 : 1;
        assert_int_equal(innov_step(&a, &P, &in, &oa), 0);
        innov_update(&b, &P, &in, &ob);
        assert_memory_equal(&a, &b, sizeof a);
        assert_int_equal(oa.inconsistent, ob.inconsistent);
        assert_memory_equal(oa.ratio, ob.ratio, sizeof oa.ratio);
        flagged += oa.inconsistent;
    }
    assert_true(flagged > 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_large_innovation_with_a_stopped_counter_flags_after_filter_and_persistence),
        cmocka_unit_test(test_large_innovation_with_moving_counters_never_flags),
        cmocka_unit_test(test_both_counters_stopped_is_a_held_wing_and_never_flags),
        cmocka_unit_test(test_release_from_the_hand_restarts_the_persistence),
        cmocka_unit_test(test_a_counter_dead_since_arming_flags_once_the_other_moves),
        cmocka_unit_test(test_stopped_counters_with_small_innovation_never_flag),
        cmocka_unit_test(test_pitch_channel_threshold_alone_is_enough),
        cmocka_unit_test(test_an_innovation_dip_restarts_the_persistence),
        cmocka_unit_test(test_a_counter_that_moves_once_restarts_its_idle_count),
        cmocka_unit_test(test_non_finite_innovation_counts_as_over),
        cmocka_unit_test(test_a_hand_sliding_one_axis_while_the_other_stays_still_never_flags),
        cmocka_unit_test(test_the_same_slide_flags_once_the_moving_count_swings_back),
        cmocka_unit_test(test_bad_params_are_refused),
        cmocka_unit_test(test_update_is_the_step_without_the_params_check),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
