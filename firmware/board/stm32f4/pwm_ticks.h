/* pwm_ticks.h: a servo pulse [ns] to timer ticks, rounded to nearest, without a 64-bit division. */
#ifndef PWM_TICKS_H
#define PWM_TICKS_H

#include <stdbool.h>
#include <stdint.h>

/* ticks = floor((pulse_ns * f + 5e8) / 1e9) for a timer clock f [Hz]. With g = gcd(f, 1e9),
 * f = g * num and 1e9 = g * den, that is floor((pulse_ns * num + floor(5e8 / g)) / den): the
 * same integer (floor((n + x) / c) = floor((n + floor(x)) / c) for integers n, c > 0), in 32
 * bits for every pulse up to p32_max (84 MHz: num 21, den 250, up to 204 ms), so one 32-bit
 * division instead of the 64-bit one (__aeabi_uldivmod, ~60 Cortex-M4 instructions a tick).
 * Longer pulses take the 64-bit formula. */
typedef struct {
    uint32_t f_hz; /* the clock these were made for */
    uint32_t num, den, half, p32_max;
    bool valid;
} pwm_ticks_t;

static inline void pwm_ticks_init(pwm_ticks_t *t, uint32_t f_hz)
{
    uint32_t a = f_hz, b = 1000000000u;
    while (b != 0u) {
        const uint32_t r = a % b;
        a = b;
        b = r;
    }
    /* a = gcd(f, 1e9) >= 1 (1e9 when f is 0: num 0, den 1) */
    t->f_hz = f_hz;
    t->num = f_hz / a;
    t->den = 1000000000u / a;
    t->half = 500000000u / a;
    t->p32_max = t->num == 0u ? UINT32_MAX : (UINT32_MAX - t->half) / t->num;
    t->valid = true;
}

/* The ticks of pulse_ns at clock f_hz (t made for f_hz, else remade first). */
static inline uint32_t pwm_ticks(pwm_ticks_t *t, uint32_t f_hz, uint32_t pulse_ns)
{
    if (!t->valid || t->f_hz != f_hz) pwm_ticks_init(t, f_hz);
    if (pulse_ns <= t->p32_max) return (pulse_ns * t->num + t->half) / t->den;
    return (uint32_t)(((uint64_t)pulse_ns * f_hz + 500000000u) / 1000000000u);
}

#endif
