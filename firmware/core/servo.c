/* Servo shaping in integer quanta so that clamp, rate limit and resolution hold exactly. */
#include "servo.h"

#include <math.h>

void servo_init(servo_state_t *s)
{
    s->beta_quanta = 0;
}

int servo_step(servo_state_t *s, const servo_params_t *p, const servo_in_t *in, servo_out_t *out)
{
    int rc = 0;
    float req = in->beta_cmd_rad;
    if (!isfinite(req)) {
        req = 0.0f;
        rc = -1;
    }
    int32_t max_q = (int32_t)floorf(p->travel_rad / p->quantum_rad + 1e-4f);
    int32_t step_q = (int32_t)floorf(p->rate_limit_rad_s / p->tick_hz / p->quantum_rad + 1e-4f);
    if (step_q < 1) step_q = 1;
    float tq = roundf(req / p->quantum_rad);
    bool clamped = false;
    int32_t target;
    if (tq > (float)max_q) {
        target = max_q;
        clamped = true;
    } else if (tq < (float)-max_q) {
        target = -max_q;
        clamped = true;
    } else {
        target = (int32_t)tq;
    }
    int32_t d = target - s->beta_quanta;
    bool limited = false;
    if (d > step_q) {
        d = step_q;
        limited = true;
    } else if (d < -step_q) {
        d = -step_q;
        limited = true;
    }
    s->beta_quanta += d;
    out->beta_rad = servo_beta_rad(s, p);
    out->pulse_us = p->pulse_neutral_us + p->pulse_us_per_deg * (out->beta_rad * (180.0f / 3.14159265358979f));
    out->clamped = clamped;
    out->rate_limited = limited;
    return rc;
}

bool servo_at_neutral(const servo_state_t *s)
{
    return s->beta_quanta == 0;
}

float servo_beta_rad(const servo_state_t *s, const servo_params_t *p)
{
    return (float)s->beta_quanta * p->quantum_rad;
}
