/* Observer code shared by the float and fixed builds. */
#include "obs.h"

#include <math.h>
#include <string.h>

#include "core_q.h"

void obs_init(obs_state_t *s) { memset(s, 0, sizeof *s); }

int obs_start(obs_state_t *s, const gains_entry_t *e, const float y[GAINS_N_OUT])
{
    const uint16_t n = e->n_states;
    if (n < 1 || n > GAINS_MAX_STATES) return -1;
    int col[GAINS_N_OUT];
    for (int m = 0; m < GAINS_N_OUT; m++) {
        col[m] = -1;
        float best = 0.0f;
        for (uint16_t j = 0; j < n; j++) {
            float c = fabsf(e->C[m * GAINS_MAX_STATES + j]);
            if (c > best) {
                best = c;
                col[m] = (int)j;
            }
        }
        if (col[m] < 0 || !isfinite(y[m])) return -1;
    }
    memset(s, 0, sizeof *s);
    for (int m = 0; m < GAINS_N_OUT; m++) {
        int j = col[m];
        s->xhat_q[j] = q_from_float(y[m] / e->C[m * GAINS_MAX_STATES + j], e->q.x);
        s->xhat[j] = ldexpf((float)s->xhat_q[j], -e->q.x);
    }
    return 0;
}
