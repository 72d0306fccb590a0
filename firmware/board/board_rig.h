/* board_rig.h: the board configuration's rig side (servo PWM frame, pulse neutral and output limits) from the rig model, for every board. */
#ifndef AEROCTL_BOARD_RIG_H
#define AEROCTL_BOARD_RIG_H

#include "app.h"
#include "board.h"

/* *bc = `base` with the servo fields from the rig (gains/models/NAME.toml [servo], rendered
 * into app_rig_t): the PWM frame (servo_hz when > 0, else the rig's pwm_frame_hz), the
 * neutral pulse, and hard output limits one degree beyond the servo's travel (the core's
 * clamp is the travel itself, so the limits catch only a core that misbehaves). Every board's
 * main calls this, so the STM32 and the host builds drive the same servo the same way. */
void board_config_from_rig(board_config_t *bc, const board_config_t *base, const app_rig_t *rig, uint32_t tick_hz,
                           float servo_hz);

#endif
