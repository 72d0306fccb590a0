/* Observer, fixed build: Q-format predictor step with int64 accumulators (Cortex-M0/M3 class). */
#include "obs.h"

#include <math.h>

#include "core_q.h"

#define NS GAINS_MAX_STATES
#define NO GAINS_N_OUT

const char *obs_numeric_build(void)
{
    return "fixed";
}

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

/*
 * Scaling and overflow. Formats come from the entry: x^ in Q(q.x), y in Q(q.y), u in Q(q.u),
 * matrices in Q(q.phi), Q(q.gamma), Q(q.l), Q(q.c). Each product of two int32 is exact in int64
 * (|p| <= 2^62); the sums of up to 16 products are plain adds in the rows the load-time bound
 * proves cannot overflow (gains_entry_t.q_nosat_rows, see dot_plain) and saturating adds in the
 * others, so an out-of-range design saturates instead of wrapping; both give the same bits
 * wherever the bound holds. Three groups are rounded separately to Q(q.x), with the shifts
 * computed once per step:
 *   C x^      : Q(q.c + q.x) -> Q(q.y), then innovation e = sat32(y - C x^) in Q(q.y)
 *   Phi x^    : Q(q.phi + q.x) -> Q(q.x)
 *   Gamma u   : Q(q.gamma + q.u) -> Q(q.x)
 *   L e       : Q(q.l + q.y) -> Q(q.x)
 * and x^+ = sat32(sum). In a bounded row whose shifts are all 2..32 the groups are rounded
 * without branches by rshift_round_bounded and added plainly (each below 2^61 + 1, so their sum is
 * below 2^63); elsewhere the rounding is q_rescale and the two adds saturate. Per step the rounding
 * error per state is <= 3 * 2^-(q.x+1) plus |L| * 2^-(q.y+1) from the innovation, plus the input
 * quantisation of y (2^-(q.y+1)) and u (2^-(q.u+1)); the equivalence test propagates these
 * through the loop to its tolerance. The float copies x^ = x^_q * 2^-q.x are a multiply by an
 * exact power of two (normal for q.x <= 31), the same bits as ldexpf.
 * Called with a compile-time n (the 12-state fast path) the compiler unrolls each bounded row's
 * sum whole; when every row is bounded (the rig's designs) one loop runs without the per-row
 * choice. The arithmetic is the same on every path and for every n.
 */
static inline __attribute__((always_inline)) void obs_step_n(obs_state_t *s, const gains_entry_t *e,
                                                            const float y[NO], float u_rad, uint16_t n)
{
    const int qx = e->q.x, qy = e->q.y;
    const uint32_t nosat = e->q_nosat_rows;
    const int from_c = e->q.c + qx, from_phi = e->q.phi + qx, from_g = e->q.gamma + e->q.u, from_l = e->q.l + qy;
    int32_t x[NS];
    OBS_UNROLL
    for (uint16_t j = 0; j < NS; j++) x[j] = s->xhat_q[j];
    /* the branch-free rounding needs every shift in 2..32: then each rounded group of a bounded
     * row is below 2^61 + 1 in magnitude and their sum of three cannot overflow either */
    const int s_c = from_c - qy, s_phi = from_phi - qx, s_g = from_g - qx, s_l = from_l - qx;
    const int shifts_ok = s_c >= 2 && s_c <= 32 && s_phi >= 2 && s_phi <= 32 && s_g >= 2 && s_g <= 32 &&
                          s_l >= 2 && s_l <= 32;
    int32_t innov_q[NO];
    for (int m = 0; m < NO; m++) {
        int64_t yq = q_from_float(y[m], qy);
        if (shifts_ok && (nosat & GAINS_NOSAT_C(m))) {
            innov_q[m] = q_sat32(yq - rshift_round_bounded(dot_plain(&e->C_q[m * NS], x, n), s_c));
        } else {
            int64_t cx = q_rescale(dot_sat(&e->C_q[m * NS], x, n), from_c, qy);
            innov_q[m] = q_sat32(q_add_sat64(yq, -cx));
        }
    }
    const int64_t uq = q_from_float(u_rad, e->q.u);
    const float x_scale = q_pow2f(-qx);
    const uint32_t rows = n >= NS ? 0xFFFFu : (1u << n) - 1u;
    if (shifts_ok && (nosat & rows) == rows) {
        /* every row bounded (the rig's designs): one loop without the per-row choice */
        for (uint16_t i = 0; i < n; i++) {
            int64_t sum = rshift_round_bounded(dot_plain(&e->Phi_q[i * NS], x, n), s_phi) +
                          rshift_round_bounded((int64_t)e->Gamma_q[i] * uq, s_g) +
                          rshift_round_bounded(dot_plain(&e->L_q[i * NO], innov_q, NO), s_l);
            int32_t xn = q_sat32(sum);
            s->xhat_q[i] = xn;
            s->xhat[i] = (float)xn * x_scale;
        }
    } else {
        for (uint16_t i = 0; i < n; i++) {
            int64_t sum;
            if (shifts_ok && (nosat & GAINS_NOSAT_X(i))) {
                sum = rshift_round_bounded(dot_plain(&e->Phi_q[i * NS], x, n), s_phi) +
                      rshift_round_bounded((int64_t)e->Gamma_q[i] * uq, s_g) +
                      rshift_round_bounded(dot_plain(&e->L_q[i * NO], innov_q, NO), s_l);
            } else {
                sum = q_rescale(dot_sat(&e->Phi_q[i * NS], x, n), from_phi, qx);
                sum = q_add_sat64(sum, q_rescale((int64_t)e->Gamma_q[i] * uq, from_g, qx));
                sum = q_add_sat64(sum, q_rescale(dot_sat(&e->L_q[i * NO], innov_q, NO), from_l, qx));
            }
            int32_t xn = q_sat32(sum);
            /* x^ is written in place: the rows read the copy x */
            s->xhat_q[i] = xn;
            s->xhat[i] = (float)xn * x_scale;
        }
    }
    const float y_scale = q_pow2f(-qy);
    for (int m = 0; m < NO; m++) s->innov[m] = (float)innov_q[m] * y_scale;
}

/* The rig's designs: 6 structural + 6 aerodynamic lag states. */
#define OBS_FAST_N 12

int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[NO], float u_rad)
{
    const uint16_t n = e->n_states;
    if (n < 1 || n > NS) return -1;
    if (n == OBS_FAST_N) obs_step_n(s, e, y, u_rad, OBS_FAST_N);
    else obs_step_n(s, e, y, u_rad, n);
    return 0;
}
