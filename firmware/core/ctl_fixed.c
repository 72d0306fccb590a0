/* Feedback, fixed build: u = -K x^ in Q formats with an int64 accumulator. */
#include "ctl.h"

#include <math.h>

#include "core_q.h"

/* Scaling and overflow: K in Q(q.k), x^ in Q(q.x); the products (exact in int64, |p| <= 2^62)
 * are summed in Q(q.k + q.x) with plain adds when the load-time bound holds for K
 * (GAINS_NOSAT_K: sum_j |K_q[j]| <= 2^32 - 1, so with |x^_q| <= 2^31 no partial sum leaves
 * 2^63 - 2^31 and the plain add equals the saturating one) and with saturating adds otherwise,
 * rounded once to Q(q.u) and saturated to int32, then negated in int64 (so -INT32_MIN cannot
 * overflow) and saturated again. The float result is a multiply of the Q(q.u) value by the exact
 * power of two 2^-q.u (the same bits as ldexpf), exact up to float rounding (24 bits). Error vs
 * exact: <= 2^-(q.u+1) plus the quantisation of K (|x^| * 2^-(q.k+1) per state). Called with
 * the rig's 12 states (compile-time n) the bounded sum is unrolled whole. */
static inline __attribute__((always_inline)) float feedback_n(const gains_entry_t *e, const obs_state_t *obs,
                                                              uint16_t n)
{
    int64_t acc = 0;
    int32_t kx;
    const int from = e->q.k + e->q.x, s = from - e->q.u;
    if (e->q_nosat_rows & GAINS_NOSAT_K) {
        _Pragma("GCC unroll 16") for (uint16_t j = 0; j < n; j++) acc += (int64_t)e->K_q[j] * obs->xhat_q[j];
        /* a bounded sum (|acc| <= 2^63 - 2^31): the same rounding in 32-bit operations */
        kx = s >= 1 && s <= 31 ? q_round_sat32(acc, s) : q_sat32(q_rescale(acc, from, e->q.u));
    } else {
        for (uint16_t j = 0; j < n; j++) acc = q_add_sat64(acc, (int64_t)e->K_q[j] * obs->xhat_q[j]);
        kx = q_sat32(q_rescale(acc, from, e->q.u));
    }
    int32_t u_q = q_sat32(-(int64_t)kx);
    return (float)u_q * q_pow2f(-e->q.u);
}

float ctl_feedback_rad(const gains_entry_t *e, const obs_state_t *obs)
{
    const uint16_t n = e->n_states < GAINS_MAX_STATES ? e->n_states : GAINS_MAX_STATES;
    return n == 12 ? feedback_n(e, obs, 12) : feedback_n(e, obs, n);
}
