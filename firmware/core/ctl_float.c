/* Feedback, float build: u = -K x^ in single precision. */
#include "ctl.h"

float ctl_feedback_rad(const gains_entry_t *e, const obs_state_t *obs)
{
    float acc = 0.0f;
    for (uint16_t j = 0; j < e->n_states && j < GAINS_MAX_STATES; j++) acc += e->K[j] * obs->xhat[j];
    return -acc;
}
