/* obs_step for both numeric builds: obs_float.c and obs_fixed.c each define their step kernel
 * obs_step_n(s, e, y, u_rad, n) (static, always inlined) and include this file after it, so the
 * size check and the 12-state fast path are written once. Not a public header. */
#ifndef AEROCTL_OBS_DISPATCH_H
#define AEROCTL_OBS_DISPATCH_H

#include "obs.h"

/* The rig's designs: 6 structural + 6 aerodynamic lag states. A compile-time n lets the compiler
 * unroll the kernel's loops whole; the arithmetic is the same for every n. */
#define OBS_FAST_N 12

int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT], float u_rad)
{
    const uint16_t n = e->n_states;
    if (n < 1 || n > GAINS_MAX_STATES) return -1;
    if (n == OBS_FAST_N)
        obs_step_n(s, e, y, u_rad, OBS_FAST_N);
    else
        obs_step_n(s, e, y, u_rad, n);
    return 0;
}

bool obs_estimate_valid(const obs_state_t *s, const gains_entry_t *e)
{
    const uint16_t n = e->n_states < GAINS_MAX_STATES ? e->n_states : GAINS_MAX_STATES;
    return n == OBS_FAST_N ? obs_valid_n(s, e, OBS_FAST_N) : obs_valid_n(s, e, n);
}

#endif
