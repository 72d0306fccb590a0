/* Innovation monitor tests: both halves of the rule, persistence, reset, bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <cmocka.h>

#include "innov.h"

static const innov_params_t P = {{8.0f, 4.0f}, 1.0f / 64.0f, 100, 25};

/* One quiet tick at counts next to run()'s start: both counters then count as alive. */
static void prime(innov_state_t *s)
{
    innov_in_t in = {{0.0f, 0.0f}, {999, -51}};
    innov_out_t o;
    assert_int_equal(innov_step(s, &P, &in, &o), 0);
}

/* Steps n ticks; counts advance by dc per tick; returns the first tick (1-based) flagged, 0 none. */
static uint32_t run(innov_state_t *s, uint32_t n, float eh, float ea, int32_t dch, int32_t dca)
{
    innov_in_t in = {{eh, ea}, {1000, -50}};
    for (uint32_t k = 1; k <= n; k++) {
        innov_out_t o;
        in.counts[0] += dch;
        in.counts[1] += dca;
        assert_int_equal(innov_step(s, &P, &in, &o), 0);
        if (o.inconsistent) return k;
    }
    return 0;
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
    p = P;
    p.filter_gain = NAN;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    p = P;
    p.persist_ticks = 0;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    p = P;
    p.thresh_counts[1] = -1.0f;
    assert_int_equal(innov_step(&s, &p, &in, &o), -1);
    assert_false(o.inconsistent);
    assert_int_equal(s.run_ticks, 0);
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
        cmocka_unit_test(test_bad_params_are_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
