/* Excitation generator (step, linear chirp, PRBS) added to the flap command for identification. */
#ifndef AEROCTL_EXC_H
#define AEROCTL_EXC_H

#include <stdbool.h>
#include <stdint.h>

#include "core_names.h"

typedef enum { EXC_NONE = 0, EXC_STEP, EXC_CHIRP, EXC_PRBS, EXC_COUNT } exc_kind_t;
extern const char exc_kind_names[EXC_COUNT][CORE_NAME_LEN];

/* One excitation run; validated by exc_start. */
typedef struct {
    exc_kind_t kind;
    float amplitude_rad;     /* step height, chirp amplitude, PRBS +/- level; |a| <= 0.2 rad */
    uint32_t duration_ticks; /* the run stops itself after this many ticks (>= 1) */
    float f0_hz, f1_hz;      /* chirp: linear sweep f0 -> f1 over duration; 0 <= f < tick_hz/2 */
    uint16_t prbs_seed;      /* PRBS: non-zero LFSR seed */
    uint16_t prbs_bit_ticks; /* PRBS: ticks per bit (>= 1) */
} exc_config_t;

typedef struct {
    float tick_hz;
    float max_amplitude_rad;
} exc_params_t;

typedef struct {
    exc_config_t cfg;
    bool active;
    uint32_t k;    /* ticks since start */
    uint16_t lfsr; /* 16-bit Fibonacci LFSR, taps 16,14,13,11 (maximal, period 65535) */
} exc_state_t;

void exc_init(exc_state_t *s);
/* Returns 0, or -1 for an invalid config (nothing changes then). */
int exc_start(exc_state_t *s, const exc_params_t *p, const exc_config_t *cfg);
void exc_stop(exc_state_t *s);
/* Value for this tick (0 when inactive); advances one tick. Deterministic in (cfg, k). */
float exc_step(exc_state_t *s, const exc_params_t *p);

#endif
