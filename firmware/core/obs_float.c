/* Observer, float build: single-precision predictor step (Cortex-M4F class). */
#include "obs.h"

#define NS GAINS_MAX_STATES
#define NO GAINS_N_OUT

const char *obs_numeric_build(void)
{
    return "float";
}

int obs_step(obs_state_t *s, const gains_entry_t *e, const float y[NO], float u_rad)
{
    const uint16_t n = e->n_states;
    if (n < 1 || n > NS) return -1;
    float innov[NO];
    for (int m = 0; m < NO; m++) {
        float cx = 0.0f;
        for (uint16_t j = 0; j < n; j++) cx += e->C[m * NS + j] * s->xhat[j];
        innov[m] = y[m] - cx;
    }
    float xn[NS];
    for (uint16_t i = 0; i < n; i++) {
        float acc = 0.0f;
        for (uint16_t j = 0; j < n; j++) acc += e->Phi[i * NS + j] * s->xhat[j];
        acc += e->Gamma[i] * u_rad;
        for (int m = 0; m < NO; m++) acc += e->L[i * NO + m] * innov[m];
        xn[i] = acc;
    }
    for (uint16_t i = 0; i < n; i++) s->xhat[i] = xn[i];
    for (int m = 0; m < NO; m++) s->innov[m] = innov[m];
    return 0;
}
