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

/*
 * Scaling and overflow. Formats come from the entry: x^ in Q(q.x), y in Q(q.y), u in Q(q.u),
 * matrices in Q(q.phi), Q(q.gamma), Q(q.l), Q(q.c). Each product of two int32 is exact in int64
 * (|p| <= 2^62); the sums of up to 16 products use saturating adds, so an out-of-range design
 * saturates instead of wrapping. Three groups are rounded separately to Q(q.x):
 *   C x^      : Q(q.c + q.x) -> Q(q.y), then innovation e = sat32(y - C x^) in Q(q.y)
 *   Phi x^    : Q(q.phi + q.x) -> Q(q.x)
 *   Gamma u   : Q(q.gamma + q.u) -> Q(q.x)
 *   L e       : Q(q.l + q.y) -> Q(q.x)
 * and x^+ = sat32(sum). Per step the rounding error per state is <= 3 * 2^-(q.x+1) plus
 * |L| * 2^-(q.y+1) from the innovation, plus the input quantisation of y (2^-(q.y+1)) and u
 * (2^-(q.u+1)); the equivalence test propagates these through the loop to its tolerance.
 */
int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[NO], float u_rad)
{
    const uint16_t n = e->n_states;
    if (n < 1 || n > NS) return -1;
    const int qx = e->q.x, qy = e->q.y;
    int32_t innov_q[NO];
    for (int m = 0; m < NO; m++) {
        int64_t acc = 0;
        for (uint16_t j = 0; j < n; j++) acc = q_add_sat64(acc, (int64_t)e->C_q[m * NS + j] * s->xhat_q[j]);
        int64_t cx = q_rescale(acc, e->q.c + qx, qy);
        int64_t yq = q_from_float(y[m], qy);
        innov_q[m] = q_sat32(q_add_sat64(yq, -cx));
    }
    const int64_t uq = q_from_float(u_rad, e->q.u);
    int32_t xn[NS];
    for (uint16_t i = 0; i < n; i++) {
        int64_t a_phi = 0;
        for (uint16_t j = 0; j < n; j++) a_phi = q_add_sat64(a_phi, (int64_t)e->Phi_q[i * NS + j] * s->xhat_q[j]);
        int64_t a_l = 0;
        for (int m = 0; m < NO; m++) a_l = q_add_sat64(a_l, (int64_t)e->L_q[i * NO + m] * innov_q[m]);
        int64_t sum = q_rescale(a_phi, e->q.phi + qx, qx);
        sum = q_add_sat64(sum, q_rescale((int64_t)e->Gamma_q[i] * uq, e->q.gamma + e->q.u, qx));
        sum = q_add_sat64(sum, q_rescale(a_l, e->q.l + qy, qx));
        xn[i] = q_sat32(sum);
    }
    for (uint16_t i = 0; i < n; i++) {
        s->xhat_q[i] = xn[i];
        s->xhat[i] = ldexpf((float)xn[i], -qx);
    }
    for (int m = 0; m < NO; m++) s->innov[m] = ldexpf((float)innov_q[m], -qy);
    return 0;
}
