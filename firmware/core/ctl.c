/* Gain scheduling state (ctl_select and ctl_step, run every tick, are inline in ctl.h). */
#include "ctl.h"

void ctl_init(ctl_state_t *s)
{
    s->entry = -1;
    s->prev_entry = -1;
    s->blend_left = 0;
}
