/* obs_step for both numeric builds: obs_float.c and obs_fixed.c each define their step kernel
 * obs_step_n(s, e, y, u_rad, n) (static, always inlined) and include this file after it, so the
 * size check and the 12-state fast path are written once. Not a public header. */
#ifndef AEROCTL_OBS_DISPATCH_H
#define AEROCTL_OBS_DISPATCH_H

#include "obs.h"

/* The rig's designs: 6 structural + 6 aerodynamic lag states. A compile-time n lets the compiler
 * unroll the kernel's loops whole; the arithmetic is the same for every n. */
#define OBS_FAST_N 12

/* The step for any other n, a function of its own: the 12-state path does not then share its
 * frame with the general loops (their registers and stack alignment). */
static __attribute__((noinline)) void obs_step_any(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT],
                                                   float u_rad, uint16_t n)
{
    obs_step_n(s, e, y, u_rad, n);
}

/* noinline: a link-time-optimised program (the lockstep runner) inlines the estimate check into
 * app_step but keeps the step a function of its own, whose unrolled kernel has the registers to
 * itself (inlined into app_step, the float step's x^ and row sums spill). */
__attribute__((noinline)) int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT], float u_rad)
{
    const uint16_t n = e->n_states;
    if (n == OBS_FAST_N)
        obs_step_n(s, e, y, u_rad, OBS_FAST_N);
    else if (n < 1 || n > GAINS_MAX_STATES)
        return -1;
    else
        obs_step_any(s, e, y, u_rad, n);
    return 0;
}

bool obs_estimate_valid(const obs_state_t *s, const gains_entry_t *e)
{
    const uint16_t n = e->n_states < GAINS_MAX_STATES ? e->n_states : GAINS_MAX_STATES;
    return n == OBS_FAST_N ? obs_valid_n(s, e, OBS_FAST_N) : obs_valid_n(s, e, n);
}

#endif
