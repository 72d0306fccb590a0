/* Observer, fixed build: Q-format predictor step with int64 accumulators (Cortex-M0/M3 class). */
#include "obs.h"

#include <math.h>

#include "core_q.h"

#define NS GAINS_MAX_STATES
#define NO GAINS_N_OUT

const char *obs_numeric_build(void) { return "fixed"; }

/* GCC and Clang both read this pragma; it unrolls the compile-time (fast-path) loops whole
 * even at -O2, which the firmware builds use (obs_float.c does the same). */
#define OBS_UNROLL _Pragma("GCC unroll 16")

/* sum_j c[j] x[j] for a row the load-time bound marked (gains_entry_bound): every product is
 * exact in int64 (|p| <= 2^62) and the row's sum_j |c[j]| <= 2^32 - 1 with |x[j]| <= 2^31 keeps
 * every partial sum within 2^63 - 2^31, so the plain add never overflows and equals the
 * saturating one. One multiply-accumulate instruction per term on the Cortex-M4 (SMLAL). */
static inline __attribute__((always_inline)) int64_t dot_plain(const int32_t *c, const int32_t *x, uint16_t n)
{
    int64_t acc = 0;
    OBS_UNROLL
    for (uint16_t j = 0; j < n; j++) acc += (int64_t)c[j] * x[j];
    return acc;
}

/* The same sum for a row without that bound: each add saturates at +/-(2^63 - 1) instead of
 * wrapping (an out-of-range design saturates, as before the bound existed). */
static inline __attribute__((always_inline)) int64_t dot_sat(const int32_t *c, const int32_t *x, uint16_t n)
{
    int64_t acc = 0;
    for (uint16_t j = 0; j < n; j++) acc = q_add_sat64(acc, (int64_t)c[j] * x[j]);
    return acc;
}

/* v * 2^-s rounded to nearest, ties away from zero: the same value as q_rshift_round, without
 * its branches, for 1 <= s <= 32 and |v| <= 2^63 - 2^31 (a bounded row's sum, or one product).
 * Scaling: round half away from zero of v / 2^s is floor((v + 2^(s-1) - [v < 0]) / 2^s); the
 * floor is taken on v + 2^63 in uint64 (no wrap: 2^63 - 2^31 + 2^31 < 2^64 - 2^63 + 2^63), where
 * a right shift is exact floor division, then the 2^(63-s) that the offset added is taken back.
 * No signed overflow and no implementation-defined shift of a negative number. */
static inline __attribute__((always_inline)) int64_t rshift_round_bounded(int64_t v, int s)
{
    const uint64_t bias = ((uint64_t)1 << 63) + ((uint64_t)1 << (s - 1)) - (uint64_t)(v < 0);
    return (int64_t)(((uint64_t)v + bias) >> s) - (int64_t)((uint64_t)1 << (63 - s));
}

/* rshift_round_bounded in 32-bit operations for 1 <= s <= 31: t = v + 2^(s-1) - [v < 0] as in
 * q_round_sat32; floor(t / 2^s) has the low word bits s..s+31 of t and the high word floor(H / 2^s)
 * of t's signed high word H, taken as ((H + 2^31) mod 2^32) / 2^s - 2^(31-s) in uint32 (a floor
 * of a non-negative number, no shift of a negative one). */
static inline __attribute__((always_inline)) int64_t round64(int64_t v, int s)
{
    const uint32_t half = (uint32_t)1 << (s - 1);
    const uint64_t t = (uint64_t)v + (half - (uint32_t)(v < 0));
    const uint32_t th = (uint32_t)(t >> 32);
    const uint32_t lo = ((uint32_t)t >> s) | (th << (32 - s));
    const uint32_t hi = ((th + 0x80000000u) >> s) - (0x80000000u >> s);
    const int32_t hs = hi <= (uint32_t)INT32_MAX ? (int32_t)hi : -(int32_t)(~hi) - 1;
    return (int64_t)hs * 4294967296 + lo;
}

/* Two rows' sums over the same x^ (each x^_j loaded once for both): a = a0 + sum_j ra[j] x[j],
 * b likewise, with plain adds (both rows bounded, see dot_plain). */
static inline __attribute__((always_inline)) void dot2_plain(const int32_t *ra, const int32_t *rb, const int32_t *x,
                                                             uint16_t n, int64_t *a, int64_t *b)
{
    int64_t sa = *a, sb = *b;
    OBS_UNROLL
    for (uint16_t j = 0; j < n; j++) {
        const int32_t xj = x[j];
        sa += (int64_t)ra[j] * xj;
        sb += (int64_t)rb[j] * xj;
    }
    *a = sa;
    *b = sb;
}

/*
 * Scaling and overflow. Formats come from the entry: x^ in Q(q.x), y in Q(q.y), matrices in
 * Q(q.phi), Q(q.gamma), Q(q.l), Q(q.c). Each row of the predictor is one int64 accumulator in
 * the format of Phi x^, Q(q.phi + q.x) =: Q(A), rounded once to Q(q.x):
 *   C x^      : Q(q.c + q.x) -> Q(q.y), then innovation e = sat32(y - C x^) in Q(q.y)
 *   x^+_i     = sat32(round(sum_j Phi_ij x^_j + Gamma_i u_a + sum_m L_im e_a,m  to Q(q.x)))
 * where the two inputs are brought, once per step, to the formats that put their products in
 * Q(A): u_a = round(u * 2^(A - q.gamma)) and e_a = e re-expressed from Q(q.y) to Q(A - q.l)
 * (a rounding when that is coarser, exact when finer), each saturated to int32. Each product
 * of two int32 is exact in int64 (|p| <= 2^62); the 15 terms are plain adds in the rows the
 * load-time bound proves cannot overflow (gains_entry_t.q_nosat_rows: sum of |Phi row|, |Gamma_i|
 * and |L row| <= 2^32 - 1, see dot_plain) and saturating adds in the others, so an out-of-range
 * design saturates instead of wrapping; both give the same bits wherever the bound holds. In a
 * bounded row the one rounding is q_round_sat32 (1 <= q.phi <= 31), elsewhere q_rescale.
 * Per step the rounding error per state is <= 2^-(q.x+1) (the one rounding), plus
 * |Gamma_i| 2^-(A-q.gamma+1) from u_a, plus sum_m |L_im| (2^-(q.y+1) + 2^-(A-q.l+1)) from the
 * innovation (the second term only when Q(A - q.l) is coarser than Q(q.y)), plus the input
 * quantisation of y (2^-(q.y+1)); test_core_equivalence.py propagates these through the loop to
 * its tolerance. Only x^_q is kept: obs_xhat forms the float copies x^_q * 2^-q.x when they are
 * read (telemetry), a multiply by an exact power of two (normal for q.x <= 31), as ldexpf.
 * Called with a compile-time n (the 12-state fast path) the compiler unrolls the bounded sums
 * whole, two rows at a time; when every row is bounded (the rig's designs) one loop runs without
 * the per-row choice. The arithmetic is the same on every path and for every n.
 */
static inline __attribute__((always_inline)) int32_t row_sat(const gains_entry_t *e, const int32_t *x, int32_t u_a,
                                                             const int32_t *e_a, uint16_t i, uint16_t n)
{
    int64_t acc = dot_sat(&e->Phi_q[i * NS], x, n);
    acc = q_add_sat64(acc, (int64_t)e->Gamma_q[i] * u_a);
    acc = q_add_sat64(acc, dot_sat(&e->L_q[i * NO], e_a, NO));
    return q_sat32(q_rescale(acc, e->q.phi + e->q.x, e->q.x));
}

/* e re-expressed from Q(from) to Q(to), saturated to int32: one rounding shift when coarser. */
static inline __attribute__((always_inline)) int32_t rescale32(int32_t v, int from, int to)
{
    const int d = from - to;
    return d >= 1 && d <= 31 ? q_round_sat32(v, d) : q_sat32(q_rescale(v, from, to));
}

static inline __attribute__((always_inline)) void obs_step_n(obs_state_t *s, const gains_entry_t *e, const float y[NO],
                                                             float u_rad, uint16_t n)
{
    const int qx = e->q.x, qy = e->q.y;
    const uint32_t nosat = e->q_nosat_rows;
    const int acc_q = e->q.phi + qx, from_c = e->q.c + qx;
    /* every row reads x^ in place and the new x^ is stored after the last row */
    const int32_t *x = s->xhat_q;
    /* the roundings without branches need their shifts in 1..32 (C x^) and 1..31 (the rows) */
    const int s_c = from_c - qy, sx = e->q.phi;
    const int c_ok = s_c >= 1 && s_c <= 32, x_ok = sx >= 1 && sx <= 31;
    int64_t cx[NO] = {0, 0};
    const int c_fast = c_ok && (nosat & (GAINS_NOSAT_C(0) | GAINS_NOSAT_C(1))) == (GAINS_NOSAT_C(0) | GAINS_NOSAT_C(1));
    /* a C row with one nonzero element (gains_entry_t.c_col1, the rig's designs) is that one
     * product: the other terms are exact zeros, so the same sum */
    const unsigned j0 = e->c_col1[0], j1 = e->c_col1[1];
    if (c_fast && j0 && j1 && j0 <= n && j1 <= n) {
        cx[0] = (int64_t)e->C_q[j0 - 1u] * x[j0 - 1u];
        cx[1] = (int64_t)e->C_q[NS + j1 - 1u] * x[j1 - 1u];
    } else if (c_fast) {
        dot2_plain(&e->C_q[0], &e->C_q[NS], x, n, &cx[0], &cx[1]);
    }
    int32_t innov_q[NO], e_a[NO];
    OBS_UNROLL
    for (int m = 0; m < NO; m++) {
        int64_t yq = q_from_float(y[m], qy);
        if (c_fast) {
            innov_q[m] = q_sat32(yq - (s_c <= 31 ? round64(cx[m], s_c) : rshift_round_bounded(cx[m], s_c)));
        } else if (c_ok && (nosat & GAINS_NOSAT_C(m))) {
            innov_q[m] = q_sat32(yq - rshift_round_bounded(dot_plain(&e->C_q[m * NS], x, n), s_c));
        } else {
            int64_t c = q_rescale(dot_sat(&e->C_q[m * NS], x, n), from_c, qy);
            innov_q[m] = q_sat32(q_sub_sat64(yq, c) /* c may be INT64_MIN: never negated */);
        }
        e_a[m] = rescale32(innov_q[m], qy, acc_q - e->q.l);
    }
    const int32_t u_a = q_from_float(u_rad, acc_q - e->q.gamma);
    const uint32_t rows = n >= NS ? 0xFFFFu : (1u << n) - 1u;
    int32_t xn[NS];
    if (x_ok && (nosat & rows) == rows) {
        /* every row bounded (the rig's designs): one loop without the per-row choice, two rows
         * at a time (each x^_j loaded once for both) */
        uint16_t i = 0;
        OBS_UNROLL
        for (; i + 1u < n; i += 2u) {
            int64_t a = (int64_t)e->Gamma_q[i] * u_a, b = (int64_t)e->Gamma_q[i + 1u] * u_a;
            dot2_plain(&e->L_q[i * NO], &e->L_q[(i + 1u) * NO], e_a, NO, &a, &b);
            dot2_plain(&e->Phi_q[i * NS], &e->Phi_q[(i + 1u) * NS], x, n, &a, &b);
            xn[i] = q_round_sat32(a, sx);
            xn[i + 1u] = q_round_sat32(b, sx);
        }
        if (i < n) {
            int64_t a =
                (int64_t)e->Gamma_q[i] * u_a + dot_plain(&e->L_q[i * NO], e_a, NO) + dot_plain(&e->Phi_q[i * NS], x, n);
            xn[i] = q_round_sat32(a, sx);
        }
    } else {
        for (uint16_t i = 0; i < n; i++) {
            if (x_ok && (nosat & GAINS_NOSAT_X(i))) {
                int64_t a = (int64_t)e->Gamma_q[i] * u_a + dot_plain(&e->L_q[i * NO], e_a, NO) +
                    dot_plain(&e->Phi_q[i * NS], x, n);
                xn[i] = q_round_sat32(a, sx);
            } else {
                xn[i] = row_sat(e, x, u_a, e_a, i, n);
            }
        }
    }
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) s->xhat_q[i] = xn[i];
    const float y_scale = q_pow2f(-qy);
    OBS_UNROLL
    for (int m = 0; m < NO; m++) s->innov[m] = (float)innov_q[m] * y_scale;
}

/* Saturated: x^_q at INT32_MAX or INT32_MIN. m = v ^ (all ones when v < 0) is |v| for v >= 0
 * and |v| - 1 below, so 2^31 - 1 exactly at those two values and less elsewhere; m + 1 then has
 * bit 31 set at them only, and one OR over the states and one test tell. */
static inline __attribute__((always_inline)) bool obs_valid_n(const obs_state_t *s, const gains_entry_t *e, uint16_t n)
{
    uint32_t any = 0;
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) {
        const uint32_t v = (uint32_t)s->xhat_q[i];
        any |= (v ^ (0u - (v >> 31))) + 1u;
    }
    /* the innovation is kept as float: saturated means exactly +-2^31 LSB of Q(q.y) */
    const float sc = q_pow2f(-e->q.y), hi = 2147483648.0f * sc, lo = -2147483648.0f * sc;
    return (any >> 31) == 0u && s->innov[0] < hi && s->innov[0] > lo && s->innov[1] < hi && s->innov[1] > lo;
}

void obs_xhat(const obs_state_t *s, const gains_entry_t *e, float x[GAINS_MAX_STATES])
{
    const float sc = q_pow2f(-e->q.x);
    const uint16_t n = e->n_states < NS ? e->n_states : NS;
    for (uint16_t i = 0; i < n; i++) x[i] = (float)s->xhat_q[i] * sc;
}

#include "obs_dispatch.h"
