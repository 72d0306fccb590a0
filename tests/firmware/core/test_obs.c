/* Observer tests, built against the float build (test_obs) and the fixed build (test_obs_fixed). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <float.h>
#include <math.h>
#include <string.h>
#include <cmocka.h>

#include "core_test_util.h"
#include "ctl.h"
#include "obs.h"

#ifdef CORE_TEST_FIXED
#define TOL   1e-5f
#define BUILD "fixed"
#else
#define TOL   1e-6f
#define BUILD "float"
#endif

/* x^_i as floats, in either build (obs_xhat) */
static float xh(const obs_state_t *s, const gains_entry_t *e, int i)
{
    float x[GAINS_MAX_STATES] = {0};
    obs_xhat(s, e, x);
    return x[i];
}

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
    assert_float_equal(xh(&s, &e, 0), 0.0f, 0.0f);
    assert_float_equal(xh(&s, &e, 1), 0.0f, 0.0f);
}

static void test_start_state_is_the_measured_positions_with_zero_rates(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    e.n_states = 12; /* the state contract: h, alpha, beta first */
    obs_state_t s;
    memset(&s, 0x55, sizeof s);
    const float y[2] = {-0.007f, -0.0875f};
    assert_int_equal(obs_start(&s, &e, y), 0);
    /* the positions as the Q-format estimate holds them (one LSB of the x format); the flap, rates and lags zero */
    const float lsb = ldexpf(1.0f, -e.q.x);
    assert_float_equal(xh(&s, &e, 0), -0.007f, lsb);
    assert_float_equal(xh(&s, &e, 1), -0.0875f, lsb);
    for (int i = 2; i < GAINS_MAX_STATES; i++) {
        assert_float_equal(xh(&s, &e, i), 0.0f, 0.0f);
        assert_int_equal(s.xhat_q[i], 0);
    }
    assert_int_equal(s.xhat_q[0], (int32_t)lroundf(ldexpf(-0.007f, e.q.x)));
    assert_int_equal(s.xhat_q[1], (int32_t)lroundf(ldexpf(-0.0875f, e.q.x)));
    assert_float_equal(s.innov[0], 0.0f, 0.0f);
    /* the first command after the start: -K [h, alpha, ...] */
    assert_float_equal(ctl_feedback_rad(&e, &s), -(0.5f * xh(&s, &e, 0) + 0.2f * xh(&s, &e, 1)), 1e-6f);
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
    assert_float_equal(xh(&s, &e, 0), 0.001f * 0.1f + 0.3f * 0.01f, TOL);
    assert_float_equal(xh(&s, &e, 1), 0.05f * 0.1f + 0.3f * -0.02f, TOL);
    assert_float_equal(s.innov[0], 0.01f, TOL);
    obs_step(&s, &e, y, 0.0f);
    float x0 = 0.001f * 0.1f + 0.003f, x1 = 0.005f - 0.006f;
    float e0 = 0.01f - x0, e1 = -0.02f - x1;
    assert_float_equal(xh(&s, &e, 0), 0.99f * x0 + 0.01f * x1 + 0.3f * e0, TOL);
    assert_float_equal(xh(&s, &e, 1), -0.02f * x0 + 0.98f * x1 + 0.3f * e1, TOL);
    /* u = -K x^ */
    float u = ctl_feedback_rad(&e, &s);
    assert_float_equal(u, -(0.5f * xh(&s, &e, 0) + 0.2f * xh(&s, &e, 1)), 2e-6f);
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
    assert_float_equal(xh(&s, &e, 0), x0, 1e-5f);
    assert_float_equal(xh(&s, &e, 1), x1, 1e-5f);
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

/* Load-time bound (gains_entry_bound): a row is marked exactly when sum_j |X_q[j]| <= 2^32 - 1,
 * where a predictor row's sum is one accumulator over Phi row i, Gamma_i and L row i together. */
static void test_bound_marks_rows_whose_sum_cannot_overflow(void **st)
{
    (void)st;
    gains_entry_t e;
    memset(&e, 0, sizeof e);
    e.n_states = 4;
    e.Phi_q[3 * GAINS_MAX_STATES + 0] = INT32_MAX;
    e.Phi_q[3 * GAINS_MAX_STATES + 1] = INT32_MAX; /* 2^32 - 2: bounded */
    e.Phi_q[2 * GAINS_MAX_STATES + 0] = INT32_MAX;
    e.Phi_q[2 * GAINS_MAX_STATES + 1] = INT32_MAX;
    e.Phi_q[2 * GAINS_MAX_STATES + 15] = 2; /* 2^32: not, even in a padding column */
    e.L_q[1 * GAINS_N_OUT + 0] = INT32_MIN;
    e.L_q[1 * GAINS_N_OUT + 1] = INT32_MIN; /* 2^32: row 1 not bounded through L */
    e.C_q[1 * GAINS_MAX_STATES + 0] = INT32_MIN;
    e.C_q[1 * GAINS_MAX_STATES + 1] = INT32_MIN;
    e.Phi_q[4 * GAINS_MAX_STATES + 0] = INT32_MIN;
    e.L_q[4 * GAINS_N_OUT + 0] = INT32_MIN; /* 2^31 + 2^31: row 4 bounded only in parts */
    e.Phi_q[5 * GAINS_MAX_STATES + 0] = INT32_MAX;
    e.Phi_q[5 * GAINS_MAX_STATES + 1] = INT32_MAX;
    e.Gamma_q[5] = 2; /* 2^32: Gamma_i is in the row's one sum */
    e.Gamma_q[6] = INT32_MAX;
    e.L_q[6 * GAINS_N_OUT + 1] = INT32_MAX;
    e.Phi_q[6 * GAINS_MAX_STATES + 2] = 1; /* 2^32 - 1: bounded */
    e.K_q[0] = INT32_MIN;
    e.K_q[5] = INT32_MAX;         /* 2^32 - 1: bounded */
    e.q_nosat_rows = 0xFFFFFFFFu; /* stale bits are overwritten */
    gains_entry_bound(&e);
    uint32_t want = 0;
    for (int i = 0; i < GAINS_MAX_STATES; i++)
        if (i != 1 && i != 2 && i != 4 && i != 5) want |= GAINS_NOSAT_X(i);
    want |= GAINS_NOSAT_C(0) | GAINS_NOSAT_K;
    assert_int_equal(e.q_nosat_rows, want);
}

#ifdef CORE_TEST_FIXED
/* An all-zero entry of n states in the formats q (the tests below set single coefficients). */
static void zero_entry(gains_entry_t *e, uint16_t n, gains_qfmt_t q)
{
    memset(e, 0, sizeof *e);
    e->n_states = n;
    e->q = q;
}

/* One step from `start` with e's bound and with every sum saturating: the same bits. */
static void assert_step_same_bits_as_saturating(const gains_entry_t *e, const obs_state_t *start,
                                                const float y[GAINS_N_OUT], obs_state_t *out)
{
    obs_state_t b = *start;
    *out = *start;
    assert_int_equal(obs_step(out, e, y, 0.0f), 0);
    gains_entry_t ref = *e;
    ref.q_nosat_rows = 0;
    assert_int_equal(obs_step(&b, &ref, y, 0.0f), 0);
    assert_memory_equal(out, &b, sizeof b);
}

/* A predictor row is one accumulator, rounded once: Phi x^, Gamma u and L e each 0.4 LSB of
 * Q(q.x) sum to 1.2 LSB and round to 1 (three separately rounded groups would give 0). */
static void test_row_sum_is_rounded_once(void **st)
{
    (void)st;
    gains_entry_t e;
    /* Q(q.phi + q.x) = Q54; u enters in Q(54 - 30) = Q24, the innovation in Q(54 - 30) = Q24 */
    zero_entry(&e, 2, (gains_qfmt_t){.phi = 30, .gamma = 30, .l = 30, .c = 30, .k = 24, .x = 24, .y = 26, .u = 26});
    e.Phi_q[0] = 1;
    e.Gamma_q[0] = 1;
    e.L_q[0] = 1;
    gains_entry_bound(&e);
    obs_state_t s;
    obs_init(&s);
    const int32_t tenths4 = 429496730; /* 0.4 * 2^30: 0.4 LSB of Q24 once multiplied by 2^-30 */
    s.xhat_q[0] = tenths4;
    const float v = ldexpf((float)tenths4, -24); /* 25.6, exact in float */
    const float y[GAINS_N_OUT] = {v, 0.0f};      /* C = 0: the innovation is y */
    assert_int_equal(obs_step(&s, &e, y, v), 0);
    assert_int_equal(s.xhat_q[0], 1);
    e.q_nosat_rows = 0; /* the saturating path rounds once too */
    obs_init(&s);
    s.xhat_q[0] = tenths4;
    assert_int_equal(obs_step(&s, &e, y, v), 0);
    assert_int_equal(s.xhat_q[0], 1);
}

/* One run of `steps` observer + feedback steps from a fixed start; the log is every state and u. */
static void run_log(const gains_entry_t *e, int steps, obs_state_t *log_s, float *log_u)
{
    obs_state_t s;
    obs_init(&s);
    for (uint16_t j = 0; j < e->n_states; j++) s.xhat_q[j] = (int32_t)(0x01234567u * (j + 1u)) >> 3;
    uint32_t r = 12345u;
    for (int k = 0; k < steps; k++) {
        r = r * 1664525u + 1013904223u;
        float y[GAINS_N_OUT] = {(float)(int32_t)r * 1e-9f, (float)(int32_t)(r * 7u) * 1e-9f};
        float u = (float)(int32_t)(r * 13u) * 1e-9f;
        if (k % 50 == 7) y[0] = 1e30f; /* saturates the measurement */
        assert_int_equal(obs_step(&s, e, y, u), 0);
        log_s[k] = s;
        log_u[k] = ctl_feedback_rad(e, &s);
    }
}

/* The plain sums the bound allows give the same bits as the saturating ones, for the 12-state
 * fast path and another n, and a row the bound refuses still saturates. */
static void test_bounded_rows_are_bit_identical_to_saturating_sums(void **st)
{
    (void)st;
    enum { STEPS = 600 };
    static obs_state_t fast_s[STEPS], sat_s[STEPS];
    static float fast_u[STEPS], sat_u[STEPS];
    const uint16_t ns[] = {12, 7};
    for (int c = 0; c < 3; c++) {
        gains_entry_t e;
        memset(&e, 0, sizeof e);
        uint16_t n = ns[c % 2];
        e.n_states = n;
        e.q = (gains_qfmt_t){.phi = 30, .gamma = 28, .l = 24, .c = 30, .k = 24, .x = 24, .y = 26, .u = 26};
        uint32_t r = 777u + (uint32_t)c;
        for (uint16_t i = 0; i < n; i++) {
            for (uint16_t j = 0; j < n; j++) {
                r = r * 1664525u + 1013904223u;
                e.Phi_q[i * GAINS_MAX_STATES + j] = (int32_t)r >> 6;
            }
            e.Phi_q[i * GAINS_MAX_STATES + i] = 1063004405; /* 0.99 in Q30 */
            e.Gamma_q[i] = (int32_t)(r * 3u);
            e.L_q[i * 2] = (int32_t)(r * 5u) >> 4;
            e.L_q[i * 2 + 1] = (int32_t)(r * 9u) >> 4;
            e.K_q[i] = (int32_t)(r * 11u) >> 5;
            e.C_q[i] = (int32_t)(r * 17u) >> 2;
            e.C_q[GAINS_MAX_STATES + i] = (int32_t)(r * 19u) >> 2;
        }
        if (c == 2) { /* row 0 and K out of the bound: their sums can saturate */
            for (uint16_t j = 0; j < n; j++) e.Phi_q[j] = INT32_MAX;
            for (uint16_t j = 0; j < n; j++) e.K_q[j] = INT32_MIN;
        }
        gains_entry_bound(&e);
        assert_true(e.q_nosat_rows & GAINS_NOSAT_X(1)); /* the fast path is exercised */
        if (c == 2) {
            assert_false(e.q_nosat_rows & GAINS_NOSAT_X(0));
            assert_false(e.q_nosat_rows & GAINS_NOSAT_K);
        }
        run_log(&e, STEPS, fast_s, fast_u);
        e.q_nosat_rows = 0; /* every sum saturating: the reference */
        run_log(&e, STEPS, sat_s, sat_u);
        assert_memory_equal(fast_s, sat_s, sizeof fast_s);
        assert_memory_equal(fast_u, sat_u, sizeof fast_u);
        if (c == 2) {
            int saturated = 0;
            for (int k = 0; k < STEPS; k++)
                saturated |= sat_s[k].xhat_q[0] == INT32_MAX || sat_s[k].xhat_q[0] == INT32_MIN;
            assert_true(saturated);
        }
    }
    /* exact ties of the rounding, both signs: Phi x^ = (2k + 1) 2^29 in Q54 (shift 30 to Q24) and
     * C x^ = (2k + 1) 2^27 in Q54 (shift 28 to Q26) are each half an LSB away from two results */
    gains_entry_t e;
    zero_entry(&e, 2, (gains_qfmt_t){.phi = 30, .gamma = 28, .l = 24, .c = 30, .k = 24, .x = 24, .y = 26, .u = 26});
    e.Phi_q[0] = 1;
    e.C_q[1] = 1;
    gains_entry_bound(&e);
    assert_int_equal(e.q_nosat_rows & (GAINS_NOSAT_X(0) | GAINS_NOSAT_C(0)), GAINS_NOSAT_X(0) | GAINS_NOSAT_C(0));
    const float y0[GAINS_N_OUT] = {0.0f, 0.0f};
    for (int32_t k = -2; k <= 1; k++) {
        obs_state_t a, after;
        obs_init(&a);
        a.xhat_q[0] = (2 * k + 1) * (1 << 29);
        a.xhat_q[1] = (2 * k + 1) * (1 << 27);
        assert_step_same_bits_as_saturating(&e, &a, y0, &after);
    }
    /* bounded rows whose rounded sum leaves int32 (both signs, and just inside): the rounding
     * without branches saturates exactly where q_sat32(q_rescale(...)) does; n = 3 also runs the
     * odd row after the pairs */
    e.n_states = 3;
    e.Phi_q[0] = INT32_MAX; /* ~2.0 in Q30 */
    e.Phi_q[GAINS_MAX_STATES + 1] = INT32_MIN;
    e.Phi_q[2 * GAINS_MAX_STATES + 2] = 1 << 30;
    gains_entry_bound(&e);
    assert_int_equal(e.q_nosat_rows & 7u, 7u);
    const int32_t xs[] = {INT32_MAX,      INT32_MIN,  1 << 29,     -(1 << 29), (1 << 29) + 1,
                          -(1 << 29) - 1, 1073741823, -1073741824, 7};
    int saturated = 0;
    for (size_t k = 0; k < sizeof xs / sizeof xs[0]; k++) {
        obs_state_t a, after;
        obs_init(&a);
        for (int j = 0; j < 3; j++) a.xhat_q[j] = xs[(k + (size_t)j) % (sizeof xs / sizeof xs[0])];
        assert_step_same_bits_as_saturating(&e, &a, y0, &after);
        for (int j = 0; j < 3; j++) saturated |= after.xhat_q[j] == INT32_MAX || after.xhat_q[j] == INT32_MIN;
    }
    assert_true(saturated);
}
#endif

#ifdef CORE_TEST_FIXED
/* With q.c + q.x == q.y a saturated C x^ sum is INT64_MIN, which the
 * innovation y - C x^ negated (undefined); it now saturates. */
static void test_saturated_output_estimate_is_never_negated(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.n_states = 4;
    e.q.c = 0;
    e.q.x = 20;
    e.q.y = 20;
    obs_state_t s;
    obs_init(&s);
    for (int j = 0; j < 4; j++) {
        e.C_q[0 * 16 + j] = INT32_MIN;
        s.xhat_q[j] = INT32_MAX;
    }
    gains_entry_bound(&e); /* the saturating path for these rows, as finalize would choose */
    const float y[2] = {0.0f, 0.0f};
    assert_int_equal(obs_step(&s, &e, y, 0.0f), 0);
    assert_true(s.innov[0] >= ldexpf(2147483647.0f, -20)); /* saturated at +2^31 LSB */
    assert_false(obs_estimate_valid(&s, &e));
}
#endif

/* The estimate check in one comparison over all states (the 12-state path and any other n):
 * a non-finite value (float) or a saturated one (fixed) at any index, or in either innovation,
 * makes it false; values next to those (the largest finite, +-(2^31 - 2), -0, -1) do not. */
static void test_estimate_check_sees_a_bad_value_at_every_index(void **st)
{
    (void)st;
    const uint16_t sizes[] = {12, 5, GAINS_MAX_STATES};
    for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; k++) {
        gains_entry_t e;
        tu_entry(&e, 0.0f, 40.0f, 1.0f);
        e.n_states = sizes[k];
        obs_state_t s;
        obs_init(&s);
        for (uint16_t i = 0; i < e.n_states; i++) {
            s.xhat[i] = (i & 1u) ? -3.0e38f : -0.0f;
            s.xhat_q[i] = (i & 1u) ? INT32_MAX - 1 : (i & 2u) ? INT32_MIN + 1 : -1;
        }
        s.innov[0] = 1.0f;
        s.innov[1] = -0.0f;
        assert_true(obs_estimate_valid(&s, &e));
        for (uint16_t i = 0; i < e.n_states; i++) {
            obs_state_t b = s;
#ifdef CORE_TEST_FIXED
            b.xhat_q[i] = (i & 1u) ? INT32_MIN : INT32_MAX;
#else
            b.xhat[i] = (i & 1u) ? NAN : -INFINITY;
#endif
            assert_false(obs_estimate_valid(&b, &e));
        }
        /* a state past n_states is not part of the estimate */
        if (e.n_states < GAINS_MAX_STATES) {
            obs_state_t b = s;
            b.xhat[e.n_states] = NAN;
            b.xhat_q[e.n_states] = INT32_MIN;
            assert_true(obs_estimate_valid(&b, &e));
        }
        for (int m = 0; m < 2; m++) {
            obs_state_t b = s;
#ifdef CORE_TEST_FIXED
            b.innov[m] = (m ? -1.0f : 1.0f) * ldexpf(1.0f, 31 - e.q.y); /* +-2^31 LSB of Q(q.y) */
#else
            b.innov[m] = m ? NAN : INFINITY;
#endif
            assert_false(obs_estimate_valid(&b, &e));
        }
    }
}

/* obs_xhat gives x^ as floats: the float build's own, the fixed build's Q(q.x) value scaled. */
static void test_xhat_as_floats(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    e.n_states = 12;
    obs_state_t s;
    obs_init(&s);
    const float y[2] = {0.01f, -0.02f};
    for (int k = 0; k < 5; k++) obs_step(&s, &e, y, 0.1f);
    float x[GAINS_MAX_STATES];
    for (int i = 0; i < GAINS_MAX_STATES; i++) x[i] = 42.0f;
    obs_xhat(&s, &e, x);
    for (int i = 0; i < 12; i++) {
#ifdef CORE_TEST_FIXED
        assert_true(x[i] == ldexpf((float)s.xhat_q[i], -e.q.x));
#else
        assert_true(x[i] == s.xhat[i]);
#endif
    }
    assert_true(x[0] != 0.0f);
    for (int i = 12; i < GAINS_MAX_STATES; i++) assert_true(x[i] == 42.0f); /* only n_states written */
}

/* C rows with one nonzero element (the rig's designs) are marked at load time and stepped as
 * one product per row: the same bits as the whole rows, in either build, also when an estimate
 * state C does not read is non-finite (the innovation is then NaN, as the whole row gives). */
static void test_single_column_c_rows_step_like_whole_rows(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 0.0f, 40.0f, 1.0f);
    e.n_states = 12;
    gains_entry_bound(&e);
    assert_int_equal(e.c_col1[0], 1); /* C = [I 0]: h and alpha */
    assert_int_equal(e.c_col1[1], 2);
    gains_entry_t whole = e;
    whole.c_col1[0] = whole.c_col1[1] = 0;
    obs_state_t a, b;
    obs_init(&a);
    obs_init(&b);
    for (int k = 0; k < 400; k++) {
        const float y[2] = {0.004f * sinf(0.03f * (float)k), -0.01f * cosf(0.05f * (float)k)};
        const float u = 0.02f * sinf(0.07f * (float)k);
        obs_step(&a, &e, y, u);
        obs_step(&b, &whole, y, u);
        assert_memory_equal(&a, &b, sizeof a);
    }
#ifndef CORE_TEST_FIXED
    a.xhat[5] = INFINITY; /* a state C does not read */
    b.xhat[5] = INFINITY;
    const float y[2] = {0.001f, 0.002f};
    obs_step(&a, &e, y, 0.0f);
    obs_step(&b, &whole, y, 0.0f);
    assert_true(isnan(a.innov[0]) && isnan(b.innov[0]) && isnan(a.innov[1]) && isnan(b.innov[1]));
    /* a non-finite x^ at any index (the single-column rows are taken only when row 0's sum is
     * finite, which every non-finite x^_j prevents), and a finite x^ whose sums overflow */
    const float bad[] = {INFINITY, -INFINITY, NAN};
    for (int j = 0; j < 12; j++)
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            obs_init(&a);
            a.xhat[j] = bad[k];
            b = a;
            obs_step(&a, &e, y, 0.0f);
            obs_step(&b, &whole, y, 0.0f);
            assert_memory_equal(&a, &b, sizeof a);
            assert_true(isnan(a.innov[0]) || isnan(a.innov[1]) || !isfinite(a.xhat[0]));
        }
    obs_init(&a);
    for (int j = 0; j < 12; j++) a.xhat[j] = FLT_MAX;
    b = a;
    obs_step(&a, &e, y, 0.0f);
    obs_step(&b, &whole, y, 0.0f);
    assert_memory_equal(&a, &b, sizeof a);
    /* x^ finite and row 0's Phi x^ + Gamma u too, the innovation term overflows it: the step
     * checks row 0 after that term, so it steps again by whole rows (the same result) */
    gains_entry_t e2 = e, whole2 = whole;
    e2.LT[0] = whole2.LT[0] = 4.0f;
    const float ybig[2] = {FLT_MAX, -FLT_MAX};
    obs_init(&a);
    b = a;
    obs_step(&a, &e2, ybig, 0.0f);
    obs_step(&b, &whole2, ybig, 0.0f);
    assert_memory_equal(&a, &b, sizeof a);
    assert_false(isfinite(a.xhat[0]));
    assert_true(isfinite(a.innov[0]) && isfinite(a.innov[1]));
#endif
    /* a second nonzero in a row, or a nonzero only in the floats, is not a single column */
    gains_entry_t two = e;
    two.C[5] = 0.5f;
    two.C_q[5] = 1 << 29;
    two.C[GAINS_MAX_STATES + 7] = 1e-12f; /* quantises to 0 */
    gains_entry_bound(&two);
    assert_int_equal(two.c_col1[0], 0);
    assert_int_equal(two.c_col1[1], 0);
}

#ifndef CORE_TEST_FIXED
/* A dense entry of n states, every element distinct and nonzero (so that reading Phi or L by
 * rows where they are held by columns changes the result), rows from a fixed pseudo-random
 * sequence. Not validated: obs_step does not need it. */
static void dense_entry(gains_entry_t *e, uint16_t n, uint32_t seed)
{
    memset(e, 0, sizeof *e);
    e->n_states = n;
    float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES] = {0}, L[GAINS_MAX_STATES * GAINS_N_OUT] = {0};
    uint32_t r = seed;
    for (uint16_t i = 0; i < n; i++) {
        for (uint16_t j = 0; j < n; j++) {
            r = r * 1664525u + 1013904223u;
            Phi[i * GAINS_MAX_STATES + j] = (i == j ? 0.6f : 0.0f) + (float)(r >> 8) * (0.08f / 16777216.0f) - 0.04f;
        }
        r = r * 1664525u + 1013904223u;
        e->Gamma[i] = (float)(r >> 8) * (0.02f / 16777216.0f);
        for (int m = 0; m < GAINS_N_OUT; m++) {
            r = r * 1664525u + 1013904223u;
            L[i * GAINS_N_OUT + m] = (float)(r >> 8) * (0.3f / 16777216.0f) - 0.1f;
        }
        e->C[0 * GAINS_MAX_STATES + i] = i == 0 ? 1.0f : 0.001f * (float)(i + 1);
        e->C[1 * GAINS_MAX_STATES + i] = i == 1 ? 1.0f : -0.002f * (float)(i + 1);
    }
    gains_entry_set_rows(e, Phi, L);
}

/* The predictor as its definition reads, row by row from the row-major matrices: row i is one
 * fused sum Phi_i0 x_0, ..., Phi_i,n-1 x_n-1, Gamma_i u, L_i0 e_0, L_i1 e_1 (obs_float.c). */
static void ref_step(float x[GAINS_MAX_STATES], float innov[GAINS_N_OUT], const gains_entry_t *e, const float y[2],
                     float u)
{
    float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES], L[GAINS_MAX_STATES * GAINS_N_OUT];
    gains_entry_get_rows(e, Phi, L);
    const uint16_t n = e->n_states;
    for (int m = 0; m < GAINS_N_OUT; m++) {
        float cx = 0.0f;
        for (uint16_t j = 0; j < n; j++) cx = fmaf(e->C[m * GAINS_MAX_STATES + j], x[j], cx);
        innov[m] = y[m] - cx;
    }
    float next[GAINS_MAX_STATES];
    for (uint16_t i = 0; i < n; i++) {
        float acc = 0.0f;
        for (uint16_t j = 0; j < n; j++) acc = fmaf(Phi[i * GAINS_MAX_STATES + j], x[j], acc);
        acc = fmaf(e->Gamma[i], u, acc);
        for (int m = 0; m < GAINS_N_OUT; m++) acc = fmaf(L[i * GAINS_N_OUT + m], innov[m], acc);
        next[i] = acc;
    }
    for (uint16_t i = 0; i < n; i++) x[i] = next[i];
}

/* The float build sums every row at once, column by column, from Phi and L held by columns:
 * bit for bit the row-by-row sums, on the 12-state fast path and the general one. */
static void test_column_sums_are_the_row_sums_bit_for_bit(void **st)
{
    (void)st;
    static const uint16_t ns[] = {12, 1, 5, 11, 13, 16};
    for (size_t c = 0; c < sizeof ns / sizeof ns[0]; c++) {
        gains_entry_t e;
        dense_entry(&e, ns[c], 12345u + (uint32_t)c);
        obs_state_t s;
        obs_init(&s);
        float x[GAINS_MAX_STATES] = {0}, innov[GAINS_N_OUT];
        for (int k = 0; k < 300; k++) {
            const float y[2] = {0.004f * sinf(0.03f * (float)k), -0.01f * cosf(0.05f * (float)k)};
            const float u = 0.02f * sinf(0.07f * (float)k);
            assert_int_equal(obs_step(&s, &e, y, u), 0);
            ref_step(x, innov, &e, y, u);
            assert_memory_equal(s.xhat, x, ns[c] * sizeof x[0]);
            assert_memory_equal(s.innov, innov, sizeof innov);
        }
        assert_true(fabsf(x[0]) > 1e-6f); /* the estimate moved */
    }
}
#endif

int main(void)
{
    const struct CMUnitTest tests[] = {
#ifdef CORE_TEST_FIXED
        cmocka_unit_test(test_saturated_output_estimate_is_never_negated),
#endif
        cmocka_unit_test(test_library_is_the_expected_numeric_build),
        cmocka_unit_test(test_zero_input_keeps_zero_estimate),
        cmocka_unit_test(test_one_step_matches_hand_computed_predictor),
        cmocka_unit_test(test_start_state_is_the_measured_positions_with_zero_rates),
        cmocka_unit_test(test_estimate_converges_to_constant_measurement_fixed_point),
        cmocka_unit_test(test_bad_size_is_refused),
        cmocka_unit_test(test_estimate_check_sees_a_bad_value_at_every_index),
        cmocka_unit_test(test_xhat_as_floats),
        cmocka_unit_test(test_single_column_c_rows_step_like_whole_rows),
#ifndef CORE_TEST_FIXED
        cmocka_unit_test(test_column_sums_are_the_row_sums_bit_for_bit),
#endif
        cmocka_unit_test(test_bound_marks_rows_whose_sum_cannot_overflow),
#ifdef CORE_TEST_FIXED
        cmocka_unit_test(test_row_sum_is_rounded_once),
        cmocka_unit_test(test_bounded_rows_are_bit_identical_to_saturating_sums),
#endif
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
