/* Observer: discrete one-step predictor x^+ = Phi x^ + Gamma u + L (y - C x^) of one gain entry. */
#ifndef AEROCTL_OBS_H
#define AEROCTL_OBS_H

#include <stdbool.h>

#include "gains.h"

/* x^ in both representations: each build steps only its own, the float build xhat and the
 * fixed build xhat_q in Q(q.x); the other one keeps what obs_init / obs_start set. Read x^ as
 * floats with obs_xhat in either build (telemetry, tests). */
typedef struct {
    float xhat[GAINS_MAX_STATES];
    int32_t xhat_q[GAINS_MAX_STATES];
    float innov[GAINS_N_OUT]; /* y - C x^ of the latest step */
} obs_state_t;

/* x^ = 0. */
void obs_init(obs_state_t *s);
/* The observer's start when control starts (arm, arm on release) and while the wing is held:
 * x^ = the measured positions (the states C reads, each y_m / C[m][j] of the state j with
 * the largest |C[m][j]|), every rate and aerodynamic lag zero, in both representations; the
 * innovation is set to 0. A held wing is exactly this state (the hand stops it); at a
 * release the predictor then starts from it instead of from an estimate the hand corrupted.
 * Returns 0, or -1 for an unusable entry (s unchanged). */
int obs_start(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT]);
/* One predictor step with measurement y = [h_m, alpha_rad] and the flap command u_rad that was
 * actually applied this tick (after servo shaping), so x^ tracks what the plant really got. */
int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT], float u_rad);
/* False when the estimate cannot be trusted: a non-finite x^ or innovation (float build), or a
 * saturated x^ or innovation (fixed build: the Q-format range is exhausted). The app trips
 * `estimate_invalid` on it while armed and restarts the estimate while disarmed. */
bool obs_estimate_valid(const obs_state_t *s, const gains_entry_t *e);
/* x^ as floats, e->n_states of them (at most GAINS_MAX_STATES): the float build's xhat, the
 * fixed build's xhat_q * 2^-q.x (a multiply by an exact power of two, the same bits as ldexpf). */
void obs_xhat(const obs_state_t *s, const gains_entry_t *e, float x[GAINS_MAX_STATES]);
/* "float" or "fixed": which numeric build this library is. */
const char *obs_numeric_build(void);

#endif
