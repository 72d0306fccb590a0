/* The unit tests' rig: app_params_t from the rendered rig parameters of the repository's rig
 * model and policy table (build/gen/rig_config.h, aeroctl.rigcodegen), the same values the
 * boards run; the core itself holds none. */
#ifndef AEROCTL_RIG_FIXTURE_H
#define AEROCTL_RIG_FIXTURE_H

#include "app.h"
#include "rig_config.h"

static inline void app_params_default(app_params_t *p, float tick_hz, const gains_storage_t *storage)
{
    (void)app_params_from_rig(p, &app_rig_config, tick_hz, storage);
}

#endif
