/* Safety supervisor: table-driven DISARMED / ARMED / FAULT machine with latched trip reasons. */
#ifndef AEROCTL_SAFETY_H
#define AEROCTL_SAFETY_H

#include <stdbool.h>
#include <stdint.h>

#include "core_names.h"

typedef enum { SAFETY_DISARMED = 0, SAFETY_ARMED, SAFETY_FAULT, SAFETY_MODE_COUNT } safety_mode_t;
extern const char safety_mode_names[SAFETY_MODE_COUNT][CORE_NAME_LEN];

/* Trip reasons; bit (1u << reason) is also the condition bit in safety_out_t.cond_mask. */
typedef enum {
    SAFETY_TRIP_NONE = 0,
    SAFETY_TRIP_STALL,               /* alpha >= +stall or <= -stall_neg */
    SAFETY_TRIP_PLUNGE_TRAVEL,       /* |h| >= plunge travel - margin */
    SAFETY_TRIP_PITCH_TRAVEL,        /* |alpha| >= pitch travel - margin */
    SAFETY_TRIP_ENC_GLITCH,          /* an encoder jumped more than physically possible */
    SAFETY_TRIP_OVERRUN,             /* tick overruns since arming > limit */
    SAFETY_TRIP_HEARTBEAT,           /* ground station silent > timeout while armed */
    SAFETY_TRIP_INVALID_CMD,         /* a malformed command arrived while armed */
    SAFETY_TRIP_SENSOR_INCONSISTENT, /* innovation monitor: a counter stopped while the wing moves */
    SAFETY_TRIP_ESTIMATE_INVALID,    /* the estimate or the feedback is not finite, or saturated (fixed) */
    SAFETY_TRIP_OBSERVER_DIVERGED,   /* |innovation| beyond the bound: C x^ far outside the travel */
    SAFETY_TRIP_COUNT
} safety_trip_t;
extern const char safety_trip_names[SAFETY_TRIP_COUNT][CORE_NAME_LEN];

/* RESET clears a latched fault (FAULT -> DISARMED once no stall/travel condition is present and
 * the encoders are healthy, like DISARM); in DISARMED and ARMED it changes nothing. */
typedef enum { SAFETY_EV_NONE = 0, SAFETY_EV_ARM, SAFETY_EV_DISARM, SAFETY_EV_RESET, SAFETY_EV_COUNT } safety_event_t;
extern const char safety_event_names[SAFETY_EV_COUNT][CORE_NAME_LEN];

/* Why an ARM (or a DISARM that clears a fault) was refused. */
typedef enum {
    SAFETY_REFUSE_NONE = 0,
    SAFETY_REFUSE_ENC_UNHEALTHY,
    SAFETY_REFUSE_NO_GAINS,
    SAFETY_REFUSE_AIRSPEED_UNCOVERED,
    SAFETY_REFUSE_SERVO_NOT_NEUTRAL,
    SAFETY_REFUSE_LIMIT_EXCEEDED, /* stall or travel condition present now */
    SAFETY_REFUSE_IN_FAULT,       /* arm from FAULT: disarm first to clear */
    SAFETY_REFUSE_COUNT
} safety_refusal_t;
extern const char safety_refusal_names[SAFETY_REFUSE_COUNT][CORE_NAME_LEN];

typedef struct {
    float stall_pos_rad;    /* +13 deg */
    float stall_neg_rad;    /* 15 deg: stall at alpha <= -stall_neg_rad */
    float plunge_travel_m;  /* 0.04 */
    float plunge_margin_m;  /* trip at |h| >= travel - margin */
    float pitch_travel_rad; /* 28 deg */
    float pitch_margin_rad;
    uint32_t overrun_limit; /* trip when periods lost to overruns since arming exceed this */
    uint32_t heartbeat_timeout_ticks;
    float innov_max_m;   /* observer_diverged when |y_h - C x^| >= this ... */
    float innov_max_rad; /* ... or |y_alpha - C x^| >= this (NaN too) */
} safety_params_t;

typedef struct {
    safety_mode_t mode;
    safety_trip_t trip;      /* first reason of the latched fault, NONE otherwise */
    uint32_t trip_cond_mask; /* conditions present at the trip */
    /* Overruns are counted in control periods lost, not in late ticks: a tick 50 periods late
     * left the loop blind for 50 periods and counts 50 (it counted 1, like a tick one period
     * late: RELIABILITY.md F4). Both saturate. */
    uint32_t overruns_since_arm;
    uint32_t overruns_total;
    uint32_t ticks_since_heartbeat; /* saturating */
    uint32_t trips_total;
} safety_state_t;

typedef struct {
    float h_m, alpha_rad;
    bool enc_glitch;          /* this tick */
    bool enc_healthy;         /* no glitch for a while */
    uint32_t missed_ticks;    /* periods the previous tick overran by (0: on time) */
    bool heartbeat;           /* a valid command from the ground station arrived this tick */
    bool invalid_cmd;         /* a malformed command arrived this tick */
    bool sensor_inconsistent; /* innov_step() flagged a stopped counter (app: only while armed) */
    bool estimate_invalid;    /* obs_estimate_valid() failed or the feedback is not finite */
    float innov_m, innov_rad; /* the observer's latest innovation (0 when it does not run) */
    safety_event_t event;     /* arm/disarm request this tick */
    bool gains_valid;         /* a validated set is active */
    bool airspeed_covered;    /* ... and has an entry for the commanded airspeed */
    bool servo_neutral;       /* applied flap command is exactly neutral */
} safety_in_t;

typedef struct {
    safety_mode_t mode;       /* after this step; the servo follows u only when ARMED */
    uint32_t cond_mask;       /* (1u << reason) for every trip condition present now */
    safety_trip_t tripped;    /* reason if this step tripped, else NONE */
    bool event_accepted;      /* the event (if any) was carried out */
    safety_refusal_t refusal; /* why it was not */
} safety_out_t;

/* Boots DISARMED. */
void safety_init(safety_state_t *s);
/* One tick: conditions are evaluated first (a trip beats a same-tick arm/disarm), then the
 * event by the transition table. A fault is cleared by a DISARM event once no stall/travel
 * condition is present and the encoders are healthy; it then goes to DISARMED. */
int safety_step(safety_state_t *s, const safety_params_t *p, const safety_in_t *in, safety_out_t *out);

#endif
