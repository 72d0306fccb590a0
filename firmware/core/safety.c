/* Safety supervisor: which condition trips in which mode, and the transitions, are tables. */
#include "safety.h"

#include <assert.h>
#include <math.h>

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))

const char safety_mode_names[SAFETY_MODE_COUNT][CORE_NAME_LEN] = {"disarmed", "armed", "fault"};
static_assert(COUNT_OF(safety_mode_names) == SAFETY_MODE_COUNT, "mode names");

const char safety_trip_names[SAFETY_TRIP_COUNT][CORE_NAME_LEN] = {
    "none",      "stall",       "plunge_travel",       "pitch_travel",     "enc_glitch",        "overrun",
    "heartbeat", "invalid_cmd", "sensor_inconsistent", "estimate_invalid", "observer_diverged",
};
static_assert(COUNT_OF(safety_trip_names) == SAFETY_TRIP_COUNT, "trip names");

const char safety_event_names[SAFETY_EV_COUNT][CORE_NAME_LEN] = {"none", "arm", "disarm", "reset"};
static_assert(COUNT_OF(safety_event_names) == SAFETY_EV_COUNT, "event names");

const char safety_refusal_names[SAFETY_REFUSE_COUNT][CORE_NAME_LEN] = {
    "none", "enc_unhealthy", "no_gains", "airspeed_uncovered", "servo_not_neutral", "limit_exceeded", "in_fault",
};
static_assert(COUNT_OF(safety_refusal_names) == SAFETY_REFUSE_COUNT, "refusal names");

/* Modes in which a present condition trips to FAULT. Disarmed, the servo already holds neutral,
 * so only a broken encoder latches (its position reference is then suspect); the rest are
 * reported in cond_mask and block arming. In FAULT the first reason stays latched. */
#define M(m) (1u << (m))
static const uint8_t trip_modes[SAFETY_TRIP_COUNT] = {
    [SAFETY_TRIP_NONE] = 0,
    [SAFETY_TRIP_STALL] = M(SAFETY_ARMED),
    [SAFETY_TRIP_PLUNGE_TRAVEL] = M(SAFETY_ARMED),
    [SAFETY_TRIP_PITCH_TRAVEL] = M(SAFETY_ARMED),
    [SAFETY_TRIP_ENC_GLITCH] = M(SAFETY_ARMED) | M(SAFETY_DISARMED),
    [SAFETY_TRIP_OVERRUN] = M(SAFETY_ARMED),
    [SAFETY_TRIP_HEARTBEAT] = M(SAFETY_ARMED),
    [SAFETY_TRIP_INVALID_CMD] = M(SAFETY_ARMED),
    [SAFETY_TRIP_SENSOR_INCONSISTENT] = M(SAFETY_ARMED),
    [SAFETY_TRIP_ESTIMATE_INVALID] = M(SAFETY_ARMED),
    [SAFETY_TRIP_OBSERVER_DIVERGED] = M(SAFETY_ARMED),
};
static_assert(COUNT_OF(trip_modes) == SAFETY_TRIP_COUNT, "trip table");

/* Event transitions: target mode and the guard that must pass. */
typedef enum { GUARD_NONE = 0, GUARD_ARM, GUARD_CLEAR, GUARD_REFUSE_FAULT } guard_t;
typedef struct {
    safety_mode_t next;
    guard_t guard;
} transition_t;
static const transition_t transitions[SAFETY_MODE_COUNT][SAFETY_EV_COUNT] = {
    [SAFETY_DISARMED] =
        {
            [SAFETY_EV_NONE] = {SAFETY_DISARMED, GUARD_NONE},
            [SAFETY_EV_ARM] = {SAFETY_ARMED, GUARD_ARM},
            [SAFETY_EV_DISARM] = {SAFETY_DISARMED, GUARD_NONE},
            [SAFETY_EV_RESET] = {SAFETY_DISARMED, GUARD_NONE},
        },
    [SAFETY_ARMED] =
        {
            [SAFETY_EV_NONE] = {SAFETY_ARMED, GUARD_NONE},
            [SAFETY_EV_ARM] = {SAFETY_ARMED, GUARD_NONE},
            [SAFETY_EV_DISARM] = {SAFETY_DISARMED, GUARD_NONE},
            [SAFETY_EV_RESET] = {SAFETY_ARMED, GUARD_NONE},
        },
    [SAFETY_FAULT] =
        {
            [SAFETY_EV_NONE] = {SAFETY_FAULT, GUARD_NONE},
            [SAFETY_EV_ARM] = {SAFETY_FAULT, GUARD_REFUSE_FAULT},
            [SAFETY_EV_DISARM] = {SAFETY_DISARMED, GUARD_CLEAR},
            [SAFETY_EV_RESET] = {SAFETY_DISARMED, GUARD_CLEAR},
        },
};
static_assert(COUNT_OF(transitions) == SAFETY_MODE_COUNT, "transition rows");
static_assert(COUNT_OF(transitions[0]) == SAFETY_EV_COUNT, "transition columns");

void safety_init(safety_state_t *s)
{
    s->mode = SAFETY_DISARMED;
    s->trip = SAFETY_TRIP_NONE;
    s->trip_cond_mask = 0;
    s->overruns_since_arm = 0;
    s->overruns_total = 0;
    s->ticks_since_heartbeat = 0;
    s->trips_total = 0;
}

#define B(r) (1u << (r))
static const uint32_t limit_mask = B(SAFETY_TRIP_STALL) | B(SAFETY_TRIP_PLUNGE_TRAVEL) | B(SAFETY_TRIP_PITCH_TRAVEL);

static uint32_t conditions(const safety_state_t *s, const safety_params_t *p, const safety_in_t *in)
{
    uint32_t c = 0;
    /* negated comparisons: NaN counts as exceeding */
    if (!(in->alpha_rad < p->stall_pos_rad) || !(in->alpha_rad > -p->stall_neg_rad)) c |= B(SAFETY_TRIP_STALL);
    /* fabsf: one instruction (the sign of a zero, which it drops, changes no comparison) */
    float h = fabsf(in->h_m);
    float a = fabsf(in->alpha_rad);
    if (!(h < p->plunge_travel_m - p->plunge_margin_m)) c |= B(SAFETY_TRIP_PLUNGE_TRAVEL);
    if (!(a < p->pitch_travel_rad - p->pitch_margin_rad)) c |= B(SAFETY_TRIP_PITCH_TRAVEL);
    if (in->enc_glitch) c |= B(SAFETY_TRIP_ENC_GLITCH);
    if (s->overruns_since_arm > p->overrun_limit) c |= B(SAFETY_TRIP_OVERRUN);
    if (s->ticks_since_heartbeat > p->heartbeat_timeout_ticks) c |= B(SAFETY_TRIP_HEARTBEAT);
    if (in->invalid_cmd) c |= B(SAFETY_TRIP_INVALID_CMD);
    if (in->sensor_inconsistent) c |= B(SAFETY_TRIP_SENSOR_INCONSISTENT);
    if (in->estimate_invalid) c |= B(SAFETY_TRIP_ESTIMATE_INVALID);
    float im = fabsf(in->innov_m);
    float ia = fabsf(in->innov_rad);
    if (!(im < p->innov_max_m) || !(ia < p->innov_max_rad)) c |= B(SAFETY_TRIP_OBSERVER_DIVERGED);
    return c;
}

static safety_refusal_t guard_check(guard_t g, uint32_t cond, const safety_in_t *in)
{
    switch (g) {
    case GUARD_ARM:
        if (!in->enc_healthy || (cond & B(SAFETY_TRIP_ENC_GLITCH))) return SAFETY_REFUSE_ENC_UNHEALTHY;
        if (!in->gains_valid) return SAFETY_REFUSE_NO_GAINS;
        if (!in->airspeed_covered) return SAFETY_REFUSE_AIRSPEED_UNCOVERED;
        if (!in->servo_neutral) return SAFETY_REFUSE_SERVO_NOT_NEUTRAL;
        if (cond & limit_mask) return SAFETY_REFUSE_LIMIT_EXCEEDED;
        return SAFETY_REFUSE_NONE;
    case GUARD_CLEAR:
        if (!in->enc_healthy || (cond & B(SAFETY_TRIP_ENC_GLITCH))) return SAFETY_REFUSE_ENC_UNHEALTHY;
        if (cond & limit_mask) return SAFETY_REFUSE_LIMIT_EXCEEDED;
        return SAFETY_REFUSE_NONE;
    case GUARD_REFUSE_FAULT: return SAFETY_REFUSE_IN_FAULT;
    case GUARD_NONE:
    default: return SAFETY_REFUSE_NONE;
    }
}

static uint32_t sat_add_u32(uint32_t a, uint32_t b) { return (b > UINT32_MAX - a) ? UINT32_MAX : a + b; }

int safety_step(safety_state_t *s, const safety_params_t *p, const safety_in_t *in, safety_out_t *out)
{
    s->overruns_total = sat_add_u32(s->overruns_total, in->missed_ticks);
    s->overruns_since_arm = sat_add_u32(s->overruns_since_arm, in->missed_ticks);
    if (in->heartbeat)
        s->ticks_since_heartbeat = 0;
    else if (s->ticks_since_heartbeat != UINT32_MAX)
        s->ticks_since_heartbeat++;

    uint32_t cond = conditions(s, p, in);
    out->cond_mask = cond;
    out->tripped = SAFETY_TRIP_NONE;
    out->event_accepted = false;
    out->refusal = SAFETY_REFUSE_NONE;

    /* the usual tick has no condition and nothing to look up (bit 0 is SAFETY_TRIP_NONE's) */
    const int first_r = (cond & ~B(SAFETY_TRIP_NONE)) ? 1 : SAFETY_TRIP_COUNT;
    for (int r = first_r; r < SAFETY_TRIP_COUNT; r++) {
        if ((cond & B(r)) && (trip_modes[r] & M(s->mode))) {
            s->mode = SAFETY_FAULT;
            s->trip = (safety_trip_t)r;
            s->trip_cond_mask = cond;
            s->trips_total++;
            out->tripped = (safety_trip_t)r;
            break;
        }
    }

    safety_event_t ev = (in->event > SAFETY_EV_NONE && in->event < SAFETY_EV_COUNT) ? in->event : SAFETY_EV_NONE;
    if (ev != SAFETY_EV_NONE) {
        if (out->tripped != SAFETY_TRIP_NONE) {
            out->refusal = SAFETY_REFUSE_IN_FAULT;
        } else {
            const transition_t *t = &transitions[s->mode][ev];
            safety_refusal_t r = guard_check(t->guard, cond, in);
            if (r == SAFETY_REFUSE_NONE) {
                if (t->next == SAFETY_ARMED && s->mode != SAFETY_ARMED) {
                    s->overruns_since_arm = 0;
                    s->ticks_since_heartbeat = 0;
                }
                if (s->mode == SAFETY_FAULT && t->next != SAFETY_FAULT) {
                    s->trip = SAFETY_TRIP_NONE;
                    s->trip_cond_mask = 0;
                }
                s->mode = t->next;
                out->event_accepted = true;
            } else {
                out->refusal = r;
            }
        }
    }
    out->mode = s->mode;
    return 0;
}
