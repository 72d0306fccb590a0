/* Feedback, float build: u = -K x^ in single precision. */
#include "ctl.h"

#include <math.h>

/* The same sum for n states, each term an explicit fused multiply-add as in obs_float.c; called
 * with the rig's 12 (a compile-time n, loop unrolled whole: ~2 instead of ~7 Cortex-M4F
 * instructions per term) or any other n, in the same order, so both give the same bits. */
static inline __attribute__((always_inline)) float feedback_n(const gains_entry_t *e, const obs_state_t *obs,
                                                              uint16_t n)
{
    float acc = 0.0f;
    _Pragma("GCC unroll 16") for (uint16_t j = 0; j < n; j++) acc = fmaf(e->K[j], obs->xhat[j], acc);
    return -acc;
}

float ctl_feedback_rad(const gains_entry_t *e, const obs_state_t *obs)
{
    const uint16_t n = e->n_states < GAINS_MAX_STATES ? e->n_states : GAINS_MAX_STATES;
    return n == 12 ? feedback_n(e, obs, 12) : feedback_n(e, obs, n);
}
