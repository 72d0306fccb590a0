/* Feedback, fixed build: u = -K x^ in Q formats with an int64 accumulator. */
#include "ctl.h"

#include <math.h>

#include "core_q.h"

/* Scaling and overflow: K in Q(q.k), x^ in Q(q.x); the products (exact in int64, |p| <= 2^62)
 * are summed with saturation in Q(q.k + q.x), rounded once to Q(q.u) and saturated to int32,
 * then negated in int64 (so -INT32_MIN cannot overflow) and saturated again. The float result
 * is exact for the Q(q.u) value up to float rounding (24 bits). Error vs exact: <= 2^-(q.u+1)
 * plus the quantisation of K (|x^| * 2^-(q.k+1) per state). */
float ctl_feedback_rad(const gains_entry_t *e, const obs_state_t *obs)
{
    int64_t acc = 0;
    for (uint16_t j = 0; j < e->n_states && j < GAINS_MAX_STATES; j++)
        acc = q_add_sat64(acc, (int64_t)e->K_q[j] * obs->xhat_q[j]);
    int32_t kx = q_sat32(q_rescale(acc, e->q.k + e->q.x, e->q.u));
    int32_t u_q = q_sat32(-(int64_t)kx);
    return ldexpf((float)u_q, -e->q.u);
}
