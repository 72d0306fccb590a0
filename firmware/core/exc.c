/* Excitation: phase and LFSR derived from the tick index only, so every run is repeatable. */
#include "exc.h"

#include <assert.h>
#include <math.h>

const char exc_kind_names[EXC_COUNT][CORE_NAME_LEN] = {"none", "step", "chirp", "prbs"};
static_assert(sizeof(exc_kind_names) / sizeof(exc_kind_names[0]) == EXC_COUNT, "names");

void exc_init(exc_state_t *s)
{
    s->cfg = (exc_config_t){.kind = EXC_NONE};
    s->active = false;
    s->k = 0;
    s->lfsr = 1;
}

int exc_start(exc_state_t *s, const exc_params_t *p, const exc_config_t *c)
{
    if (c->kind <= EXC_NONE || c->kind >= EXC_COUNT) return -1;
    if (!isfinite(c->amplitude_rad) || fabsf(c->amplitude_rad) > p->max_amplitude_rad) return -1;
    if (c->duration_ticks < 1) return -1;
    if (c->kind == EXC_CHIRP) {
        float nyq = 0.5f * p->tick_hz;
        if (!isfinite(c->f0_hz) || !isfinite(c->f1_hz) || c->f0_hz < 0.0f || c->f1_hz < 0.0f || c->f0_hz >= nyq ||
            c->f1_hz >= nyq)
            return -1;
    }
    if (c->kind == EXC_PRBS && (c->prbs_seed == 0 || c->prbs_bit_ticks < 1)) return -1;
    s->cfg = *c;
    s->active = true;
    s->k = 0;
    s->lfsr = c->prbs_seed;
    return 0;
}

void exc_stop(exc_state_t *s) { s->active = false; }

float exc_step(exc_state_t *s, const exc_params_t *p)
{
    if (!s->active) return 0.0f;
    if (s->k >= s->cfg.duration_ticks) {
        s->active = false;
        return 0.0f;
    }
    const exc_config_t *c = &s->cfg;
    float v = 0.0f;
    switch (c->kind) {
    case EXC_STEP: v = c->amplitude_rad; break;
    case EXC_CHIRP: {
        /* phase/(2 pi) = f0 t + (f1 - f0) t^2 / (2 T), t = k / tick_hz, T = duration / tick_hz;
         * only the fractional cycle is kept so sinf sees |arg| <= 2 pi. */
        float t = (float)s->k / p->tick_hz;
        float T = (float)c->duration_ticks / p->tick_hz;
        float cyc = c->f0_hz * t + (c->f1_hz - c->f0_hz) * t * t / (2.0f * T);
        cyc -= floorf(cyc);
        v = c->amplitude_rad * sinf(6.28318530717959f * cyc);
        break;
    }
    case EXC_PRBS:
        if (s->k > 0 && s->k % c->prbs_bit_ticks == 0) {
            uint16_t x = s->lfsr;
            uint16_t bit = (uint16_t)(((x >> 0) ^ (x >> 2) ^ (x >> 3) ^ (x >> 5)) & 1u);
            s->lfsr = (uint16_t)((x >> 1) | (bit << 15));
        }
        v = (s->lfsr & 1u) ? c->amplitude_rad : -c->amplitude_rad;
        break;
    default: break;
    }
    s->k++;
    return v;
}
