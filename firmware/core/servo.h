/* Servo shaping: clamp, rate limit and quantise the flap command; flap angle -> pulse width. */
#ifndef AEROCTL_SERVO_H
#define AEROCTL_SERVO_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    float travel_rad;       /* +/- clamp, 32 deg */
    float rate_limit_rad_s; /* 4.75 */
    float quantum_rad;      /* command resolution, 0.016 deg */
    float tick_hz;          /* step rate */
    float pulse_neutral_us; /* pulse_us = pulse_neutral_us + pulse_us_per_deg * beta_deg */
    float pulse_us_per_deg;
    /* From the values above (servo_params_derive; app_params_from_rig calls it), so the tick does
     * not divide them again: the travel and the most a tick moves, in quanta. step_quanta 0 (not
     * derived, e.g. a params struct filled by hand) makes servo_step derive both in every step
     * instead, the same values. */
    int32_t max_quanta;  /* floor(travel_rad / quantum_rad + 1e-4) */
    int32_t step_quanta; /* floor(rate_limit_rad_s / tick_hz / quantum_rad + 1e-4), at least 1 */
} servo_params_t;

typedef struct {
    int32_t beta_quanta; /* applied command in quanta of quantum_rad */
} servo_state_t;

typedef struct {
    float beta_cmd_rad; /* requested command (from feedback + excitation, or 0 for neutral) */
} servo_in_t;

typedef struct {
    float beta_rad; /* applied command after clamp, rate limit and quantisation */
    float pulse_us;
    bool clamped;      /* the request exceeded travel */
    bool rate_limited; /* the request was further than one tick's step */
} servo_out_t;

void servo_init(servo_state_t *s);
/* Fill p->max_quanta and p->step_quanta from the other fields (call again after changing them). */
void servo_params_derive(servo_params_t *p);
/* Quantise the clamped request to quanta, then move at most floor(rate/tick/quantum) quanta
 * (at least 1) toward it, so the applied value never exceeds the rate limit. Returns 0, or
 * -1 if the request is not finite (treated as neutral). */
int servo_step(servo_state_t *s, const servo_params_t *p, const servo_in_t *in, servo_out_t *out);
/* Inline, as they are read several times a tick. */
static inline bool servo_at_neutral(const servo_state_t *s) { return s->beta_quanta == 0; }
static inline float servo_beta_rad(const servo_state_t *s, const servo_params_t *p)
{
    return (float)s->beta_quanta * p->quantum_rad;
}

#endif
