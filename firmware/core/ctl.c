/* Gain scheduling and bump-free blending, shared by the float and fixed builds. */
#include "ctl.h"

void ctl_init(ctl_state_t *s)
{
    s->entry = -1;
    s->prev_entry = -1;
    s->blend_left = 0;
}

int ctl_select(ctl_state_t *s, const ctl_params_t *p, const gains_set_t *set, float airspeed_m_s)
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

int ctl_step(ctl_state_t *s, const ctl_params_t *p, const gains_set_t *set, const obs_state_t *obs, ctl_out_t *out)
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
