/* Feedback u = -K x^ of the scheduled gain entry, with bump-free blending between entries. */
#ifndef AEROCTL_CTL_H
#define AEROCTL_CTL_H

#include <stdint.h>

#include "gains.h"
#include "obs.h"

/*
 * Switching: all entries of a set share the state contract (same n_states and q.x, checked by
 * gains_set_validate), so x^ is kept across a switch and the observer uses the new entry at
 * once (it models the plant at the new airspeed). The feedback is blended linearly over
 * blend_ticks: u = (1 - w) (-K_old x^) + w (-K_new x^), w = 1 - blend_left / blend_ticks.
 * Blending u (not the gains) keeps u continuous for any x^, costs one extra n-term dot
 * product during the blend, and a new switch in mid-blend starts from the old entry that was
 * being left (a small step of at most the remaining blend; the servo rate limit bounds it).
 */
typedef struct {
    uint16_t blend_ticks; /* 0 = switch at once */
} ctl_params_t;

typedef struct {
    int16_t entry;       /* active entry index, -1 = none (airspeed not covered / no set) */
    int16_t prev_entry;  /* entry being blended away from, -1 = none */
    uint16_t blend_left; /* ticks of blend remaining */
} ctl_state_t;

typedef struct {
    float u_rad;   /* feedback command, -K x^ (blended) */
    float blend_w; /* 1 = entirely the active entry */
    int16_t entry;
} ctl_out_t;

void ctl_init(ctl_state_t *s);
/* -K x^ of one entry in the build's numeric type (ctl_float.c / ctl_fixed.c). */
float ctl_feedback_rad(const gains_entry_t *e, const obs_state_t *obs);

/* ctl_select and ctl_step run every tick: inline (shared by both numeric builds). */

/* Pick the entry covering airspeed_m_s; starts a blend if it changed. Returns the entry index
 * or -1 if not covered (entry becomes -1, feedback 0). */
static inline int ctl_select(ctl_state_t *s, const ctl_params_t *p, const gains_set_t *set, float airspeed_m_s)
{
    int idx = gains_set_find(set, airspeed_m_s);
    if (idx < 0) {
        ctl_init(s);
        return -1;
    }
    if (idx != s->entry) {
        s->prev_entry = s->entry; /* -1 when coming from none: nothing to blend from */
        s->blend_left = (s->entry >= 0) ? p->blend_ticks : 0;
        s->entry = (int16_t)idx;
    }
    return idx;
}

/* Feedback for this tick from x^ (x^[k|k-1]). Returns 0, or -1 without an active entry. */
static inline int ctl_step(ctl_state_t *s, const ctl_params_t *p, const gains_set_t *set, const obs_state_t *obs,
                           ctl_out_t *out)
{
    out->entry = s->entry;
    if (s->entry < 0 || s->entry >= set->n_entries) {
        out->u_rad = 0.0f;
        out->blend_w = 1.0f;
        return -1;
    }
    float u_new = ctl_feedback_rad(&set->entry[s->entry], obs);
    if (s->blend_left > 0 && s->prev_entry >= 0 && s->prev_entry < set->n_entries && p->blend_ticks > 0) {
        float w = 1.0f - (float)s->blend_left / (float)p->blend_ticks;
        float u_old = ctl_feedback_rad(&set->entry[s->prev_entry], obs);
        out->u_rad = (1.0f - w) * u_old + w * u_new;
        out->blend_w = w;
        s->blend_left--;
    } else {
        s->blend_left = 0;
        out->u_rad = u_new;
        out->blend_w = 1.0f;
    }
    return 0;
}

#endif
