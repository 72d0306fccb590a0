/* Innovation monitor: sustained innovation plus a stopped counter = an inconsistent sensor. */
#include "innov.h"

#include <math.h>

/* the per-channel loops run twice: unrolled, they cost no loop or index arithmetic */
#define INNOV_UNROLL _Pragma("GCC unroll 2")

void innov_init(innov_state_t *s)
{
    for (int i = 0; i < GAINS_N_OUT; i++) {
        s->mean_abs_counts[i] = 0.0f;
        s->idle_ticks[i] = 0;
        s->last_counts[i] = 0;
        s->move_ref[i] = 0;
        s->move_age[i] = 0;
        s->swing_ext[i] = 0;
        s->swing_dir[i] = 0;
        s->swing_age[i] = UINT32_MAX;
        s->swing_turn_age[i] = 0;
        s->swing_since[i] = 0;
    }
    s->run_ticks = 0;
    s->primed = false;
}

static uint32_t sat_inc(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

bool innov_params_valid(const innov_params_t *p)
{
    if (!(p->filter_gain > 0.0f && p->filter_gain <= 1.0f) || p->persist_ticks < 1 || p->move_ticks < 1 ||
        p->reverse_ticks < 1)
        return false;
    INNOV_UNROLL
    for (int i = 0; i < GAINS_N_OUT; i++)
        if (!(p->thresh_counts[i] > 0.0f)) return false;
    return true;
}

int innov_step(innov_state_t *s, const innov_params_t *p, const innov_in_t *in, innov_out_t *out)
{
    if (!innov_params_valid(p)) {
        out->inconsistent = false;
        INNOV_UNROLL
        for (int i = 0; i < GAINS_N_OUT; i++) out->ratio[i] = 0.0f;
        return -1;
    }
    innov_update(s, p, in, out);
    return 0;
}

void innov_update(innov_state_t *s, const innov_params_t *p, const innov_in_t *in, innov_out_t *out)
{
    bool over = false;
    INNOV_UNROLL
    for (int i = 0; i < GAINS_N_OUT; i++) {
        float e = in->innov_counts[i];
        float a = isnan(e) ? INFINITY : fabsf(e);
        float m = s->mean_abs_counts[i];
        m = isinf(a) ? INFINITY : m + p->filter_gain * (a - m);
        s->mean_abs_counts[i] = m;
        out->ratio[i] = m / p->thresh_counts[i];
        if (!(m < p->thresh_counts[i])) over = true;
    }
    s->run_ticks = over ? sat_inc(s->run_ticks) : 0u;

    bool idle[GAINS_N_OUT], moving[GAINS_N_OUT], swinging[GAINS_N_OUT];
    INNOV_UNROLL
    for (int i = 0; i < GAINS_N_OUT; i++) {
        bool same = s->primed && in->counts[i] == s->last_counts[i];
        s->idle_ticks[i] = same ? sat_inc(s->idle_ticks[i]) : 0u;
        s->last_counts[i] = in->counts[i];
        idle[i] = s->idle_ticks[i] >= p->persist_ticks;
        /* moving: the count went thresh_counts or more away from a reference within the last
         * move_ticks (a creep of a few counts, as the wing settles in a hand, is not) */
        float d = (float)(in->counts[i] - s->move_ref[i]);
        if (!s->primed || fabsf(d) >= p->thresh_counts[i]) {
            s->move_ref[i] = in->counts[i];
            s->move_age[i] = s->primed ? 0u : p->move_ticks;
        } else {
            s->move_age[i] = sat_inc(s->move_age[i]);
        }
        moving[i] = s->move_age[i] < p->move_ticks;
        /* swinging: the count came back thresh_counts or more from the furthest count it
         * reached going one way, within persist_ticks of reaching it (a free wing's mode; not
         * a hand taking the wing somewhere, nor an axis creeping back under a holding hand) */
        bool reversed = false;
        s->swing_turn_age[i] = sat_inc(s->swing_turn_age[i]);
        if (!s->primed) {
            s->swing_ext[i] = in->counts[i];
            s->swing_dir[i] = 0;
            s->swing_turn_age[i] = 0;
        } else {
            float back = (float)(in->counts[i] - s->swing_ext[i]); /* > 0: above the extreme */
            bool further = (s->swing_dir[i] > 0 && back > 0.0f) || (s->swing_dir[i] < 0 && back < 0.0f);
            if (further) {
                s->swing_ext[i] = in->counts[i];
                s->swing_turn_age[i] = 0;
            } else if (fabsf(back) >= p->thresh_counts[i]) {
                reversed = s->swing_dir[i] != 0 && s->swing_turn_age[i] <= p->persist_ticks;
                s->swing_dir[i] = (int8_t)(back > 0.0f ? 1 : -1);
                s->swing_ext[i] = in->counts[i];
                s->swing_turn_age[i] = 0;
            }
        }
        /* an episode of swinging starts at a reversal after none for reverse_ticks */
        if (reversed && s->swing_age[i] >= p->reverse_ticks)
            s->swing_since[i] = 0;
        else
            s->swing_since[i] = sat_inc(s->swing_since[i]);
        s->swing_age[i] = reversed ? 0u : sat_inc(s->swing_age[i]);
        swinging[i] = s->swing_age[i] < p->reverse_ticks && s->swing_since[i] >= p->swing_min_ticks;
    }
    s->primed = true;
    /* a stopped counter while the other moves and swings; nothing moving is a wing at rest or
     * held (innov.h), which also restarts the innovation persistence, so that after a release from
     * the hand (plunge moves at once, the pitch count only some ticks later) the hold's
     * innovation is not counted */
    bool stopped = (idle[ENC_PLUNGE] && moving[ENC_PITCH] && swinging[ENC_PITCH]) ||
        (idle[ENC_PITCH] && moving[ENC_PLUNGE] && swinging[ENC_PLUNGE]);
    bool any_recent = false; /* some channel moved thresh_counts within persist_ticks */
    INNOV_UNROLL
    for (int i = 0; i < GAINS_N_OUT; i++) any_recent = any_recent || s->move_age[i] < p->persist_ticks;
    if (!any_recent) s->run_ticks = 0;
    out->inconsistent = s->run_ticks >= p->persist_ticks && stopped;
}
