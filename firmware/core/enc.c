/* Encoder decoding: unwrap 16-bit counters by the shortest signed step, reject impossible jumps. */
#include "enc.h"

#include <assert.h>

const char enc_channel_names[ENC_COUNT][CORE_NAME_LEN] = {"plunge", "pitch"};
static_assert(sizeof(enc_channel_names) / sizeof(enc_channel_names[0]) == ENC_COUNT, "names");

void enc_init(enc_state_t *s, const enc_in_t *first)
{
    for (int c = 0; c < ENC_COUNT; c++) {
        s->last_raw_counts[c] = first->raw_counts[c];
        s->counts[c] = 0;
    }
    s->glitch_total = 0;
    s->ticks_since_glitch = UINT32_MAX;
    s->glitch_now = false;
}

int enc_step(enc_state_t *s, const enc_params_t *p, const enc_in_t *in, enc_out_t *out)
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
