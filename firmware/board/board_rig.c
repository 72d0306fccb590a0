/* board_rig.c: servo fields of board_config_t from the rig parameters (board_rig.h). */
#include "board_rig.h"

#include <math.h>

void board_config_from_rig(board_config_t *bc, const board_config_t *base, const app_rig_t *rig, uint32_t tick_hz,
                           float servo_hz)
{
    *bc = *base;
    bc->tick_hz = tick_hz;
    bc->pwm_frame_hz = (uint32_t)lround(servo_hz > 0.0f ? (double)servo_hz : (double)rig->servo_pwm_frame_hz);
    bc->pulse_neutral_ns = (uint32_t)lround((double)rig->servo_pulse_neutral_us * 1000.0);
    double span_us = fabs(((double)rig->servo_travel_deg + 1.0) * (double)rig->servo_pulse_us_per_deg);
    bc->pulse_min_ns = (uint32_t)lround(((double)rig->servo_pulse_neutral_us - span_us) * 1000.0);
    bc->pulse_max_ns = (uint32_t)lround(((double)rig->servo_pulse_neutral_us + span_us) * 1000.0);
}
