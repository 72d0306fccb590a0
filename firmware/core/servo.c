/* Servo shaping in integer quanta so that clamp, rate limit and resolution hold exactly. */
#include "servo.h"

#include <math.h>

/* (int32_t)floorf(v) without the libm call where |v| < 2^31: the truncation t is exact and one
 * too high only for a negative v with a fraction ((float)t is exact there: a float of 2^24 or
 * more is an integer, so then t == v). Elsewhere floorf itself. */
static int32_t floor_i32(float v)
{
    if (!(v >= -2147483648.0f && v < 2147483648.0f)) return (int32_t)floorf(v);
    const int32_t t = (int32_t)v;
    return (float)t > v ? t - 1 : t;
}

/* roundf(v) (half away from zero) without the libm call where |v| < 2^23: t = trunc(v) and the
 * fraction v - t are exact, and the result is an integer of a few bits; the only difference
 * from roundf is the sign of a zero result, which no caller can see (compared, then converted to
 * int32). A larger v is already an integer; NaN and infinities go to roundf. */
static float round_half_away(float v)
{
    if (!(fabsf(v) < 8388608.0f)) return roundf(v);
    int32_t t = (int32_t)v;
    const float r = v - (float)t;
    if (r >= 0.5f)
        t++;
    else if (r <= -0.5f)
        t--;
    return (float)t;
}

void servo_init(servo_state_t *s) { s->beta_quanta = 0; }

static void quanta(const servo_params_t *p, int32_t *max_q, int32_t *step_q)
{
    *max_q = floor_i32(p->travel_rad / p->quantum_rad + 1e-4f);
    *step_q = floor_i32(p->rate_limit_rad_s / p->tick_hz / p->quantum_rad + 1e-4f);
    if (*step_q < 1) *step_q = 1;
}

void servo_params_derive(servo_params_t *p) { quanta(p, &p->max_quanta, &p->step_quanta); }

int servo_step(servo_state_t *s, const servo_params_t *p, const servo_in_t *in, servo_out_t *out)
{
    int rc = 0;
    float req = in->beta_cmd_rad;
    if (!isfinite(req)) {
        req = 0.0f;
        rc = -1;
    }
    int32_t max_q = p->max_quanta, step_q = p->step_quanta;
    if (step_q < 1) quanta(p, &max_q, &step_q); /* not derived */
    float tq = round_half_away(req / p->quantum_rad);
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
