/* Encoder decoding: 16-bit wrapping counters -> unwrapped counts relative to power-up -> SI units. */
#ifndef AEROCTL_ENC_H
#define AEROCTL_ENC_H

#include <stdbool.h>
#include <stdint.h>

#include "core_names.h"

typedef enum { ENC_PLUNGE = 0, ENC_PITCH = 1, ENC_COUNT = 2 } enc_channel_t;
extern const char enc_channel_names[ENC_COUNT][CORE_NAME_LEN];

typedef struct {
    float m_per_count;                /* plunge resolution, e.g. 1e-5 */
    float rad_per_count;              /* pitch resolution, e.g. 2*pi/10000 */
    int32_t glitch_counts[ENC_COUNT]; /* a per-tick |delta| above this is physically impossible */
    uint32_t healthy_after_ticks;     /* ticks without a glitch before the encoders count as healthy */
} enc_params_t;

typedef struct {
    uint16_t last_raw_counts[ENC_COUNT]; /* last accepted raw reading */
    int32_t counts[ENC_COUNT];           /* unwrapped, relative to the reading at init */
    uint32_t glitch_total;               /* glitches since init */
    uint32_t ticks_since_glitch;         /* saturating */
    bool glitch_now;                     /* a glitch in the latest step */
} enc_state_t;

typedef struct {
    uint16_t raw_counts[ENC_COUNT]; /* hardware counters, free-running, wrapping */
} enc_in_t;

typedef struct {
    float h_m;       /* plunge, positive down */
    float alpha_rad; /* pitch, positive nose up */
    int32_t counts[ENC_COUNT];
    bool glitch; /* a channel jumped more than its threshold this tick (sample rejected) */
} enc_out_t;

/* Zero both channels at the current readings (power-up). */
void enc_init(enc_state_t *s, const enc_in_t *first);
/* Unwrap one reading. A glitching channel keeps its last accepted value and reference, so a
 * single bad read recovers next tick while a lasting jump keeps glitching. Returns 0, or 1 when
 * this tick glitched. */
static inline int enc_step(enc_state_t *s, const enc_params_t *p, const enc_in_t *in, enc_out_t *out);
/* Inline: the tick reads it once or twice and a call would cost more than the comparison. */
static inline bool enc_healthy(const enc_state_t *s, const enc_params_t *p)
{
    return s->ticks_since_glitch >= p->healthy_after_ticks;
}

/* Inline: run every tick (unwrap by the shortest signed step, reject impossible jumps). */
static inline int enc_step(enc_state_t *s, const enc_params_t *p, const enc_in_t *in, enc_out_t *out)
{
    bool glitch = false;
    _Pragma("GCC unroll 2") /* both channels: no loop or index arithmetic */
        for (int c = 0; c < ENC_COUNT; c++)
    {
        /* modular difference, mapped to -32768..32767: the shortest way round the wrap */
        uint16_t d16 = (uint16_t)(in->raw_counts[c] - s->last_raw_counts[c]);
        int32_t d = d16 >= 0x8000u ? (int32_t)d16 - 0x10000 : (int32_t)d16;
        int32_t mag = d < 0 ? -d : d;
        if (mag > p->glitch_counts[c]) {
            glitch = true; /* keep last accepted reading and reference */
            continue;
        }
        s->last_raw_counts[c] = in->raw_counts[c];
        /* saturating: 2^31 counts is beyond any travel (the travel limits trip long before),
         * but the int32 accumulator must not overflow on an encoder that keeps turning */
        int64_t sum = (int64_t)s->counts[c] + d;
        s->counts[c] = sum > INT32_MAX ? INT32_MAX : (sum < INT32_MIN ? INT32_MIN : (int32_t)sum);
    }
    s->glitch_now = glitch;
    if (glitch) {
        s->glitch_total++;
        s->ticks_since_glitch = 0;
    } else if (s->ticks_since_glitch != UINT32_MAX) {
        s->ticks_since_glitch++;
    }
    out->counts[ENC_PLUNGE] = s->counts[ENC_PLUNGE];
    out->counts[ENC_PITCH] = s->counts[ENC_PITCH];
    out->h_m = (float)s->counts[ENC_PLUNGE] * p->m_per_count;
    out->alpha_rad = (float)s->counts[ENC_PITCH] * p->rad_per_count;
    out->glitch = glitch;
    return glitch ? 1 : 0;
}

#endif
