/* Encoder decoding: names and start-up (enc_step, run every tick, is inline in enc.h). */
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
