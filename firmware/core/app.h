/* The whole control tick: app_step() is called once per tick by every board's main. */
#ifndef AEROCTL_APP_H
#define AEROCTL_APP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core_names.h"

#include "ctl.h"
#include "enc.h"
#include "exc.h"
#include "gains.h"
#include "innov.h"
#include "obs.h"
#include "safety.h"
#include "servo.h"

#define APP_MAX_CMDS_PER_TICK 8
#define APP_HOLD_HISTORY      8 /* ticks over which a release's speed is judged */

typedef enum {
    APP_CMD_NONE = 0,
    APP_CMD_ARM,          /* arg.arm_hash: arms only if that set is active at the point of arming */
    APP_CMD_DISARM,       /* also clears a fault once its condition is gone */
    APP_CMD_SET_AIRSPEED, /* the tunnel airspeed, selects the schedule entry */
    APP_CMD_EXC_START,    /* only while armed */
    APP_CMD_EXC_STOP,
    APP_CMD_SET_DECIMATION, /* telemetry every N ticks, N >= 1 */
    APP_CMD_UPLOAD_ENTRY,   /* stage one entry (index 0 restarts staging) */
    APP_CMD_COMMIT_GAINS,   /* validate + swap the staged set; only while disarmed */
    APP_CMD_SAVE_GAINS,     /* persist the active set to the A/B storage; only while disarmed */
    APP_CMD_HEARTBEAT,
    APP_CMD_ARM_ON_RELEASE, /* arg.arm_hash; wait disarmed-but-ready; arm on the first tick the wing moves after a hold, only on that set */
    APP_CMD_RESET, /* clear a latched fault once its condition is gone (no effect otherwise) */
    APP_CMD_COUNT
} app_cmd_kind_t;
extern const char app_cmd_names[APP_CMD_COUNT][CORE_NAME_LEN];

typedef struct {
    uint16_t index; /* 0 .. n_entries-1, in order */
    uint16_t n_entries;
    char set_name[GAINS_NAME_LEN];
    uint8_t set_hash[GAINS_HASH_LEN];
    const gains_entry_t *entry; /* owned by the caller; copied during app_step */
} app_upload_t;

/* A received, already authenticated command (the link layer decodes LCM into this). */
typedef struct {
    app_cmd_kind_t kind;
    uint32_t seq; /* echoed in the ack */
    union {
        float airspeed_m_s;               /* SET_AIRSPEED */
        exc_config_t exc;                 /* EXC_START */
        uint16_t decimation;              /* SET_DECIMATION */
        app_upload_t upload;              /* UPLOAD_ENTRY */
        uint8_t arm_hash[GAINS_HASH_LEN]; /* ARM, ARM_ON_RELEASE: the set the operator named */
    } arg;
} app_cmd_t;

typedef enum {
    APP_NACK_NONE = 0,
    APP_NACK_UNKNOWN_CMD,
    APP_NACK_BAD_ARG,     /* also trips INVALID_CMD when armed */
    APP_NACK_ARM_REFUSED, /* detail = safety_refusal_t */
    APP_NACK_NOT_DISARMED,
    APP_NACK_NOT_ARMED,
    APP_NACK_GAINS, /* detail = gains_err_t (negative) */
    APP_NACK_NO_STORAGE,
    APP_NACK_BUSY,          /* a second arm/disarm in the same tick, or too many commands */
    APP_NACK_HASH_MISMATCH, /* ARM named another set than the one active when arming */
    APP_NACK_COUNT
} app_nack_t;
extern const char app_nack_names[APP_NACK_COUNT][CORE_NAME_LEN];

typedef struct {
    uint32_t seq;
    app_cmd_kind_t kind;
    bool ok;
    app_nack_t reason;
    int32_t detail;
    safety_mode_t mode; /* after this tick */
    safety_trip_t trip;
    uint32_t cond_mask;                 /* safety conditions present this tick (bit per safety_trip_t) */
    float h_m, alpha_rad;               /* measured this tick: the values a refusal is about */
    float limit;                        /* the threshold of the first limit condition present [m or rad], 0 none */
    uint16_t staged_count;              /* entries staged so far */
    uint8_t gains_hash[GAINS_HASH_LEN]; /* active set */
} app_ack_t;

/* Status bits in telemetry (besides the safety cond_mask). */
typedef enum {
    APP_STATUS_ENC_UNHEALTHY = 0,
    APP_STATUS_NO_GAINS,
    APP_STATUS_AIRSPEED_UNCOVERED,
    APP_STATUS_SERVO_CLAMPED,
    APP_STATUS_SERVO_RATE_LIMITED,
    APP_STATUS_SERVO_NEUTRAL,
    APP_STATUS_EXC_ACTIVE,
    APP_STATUS_BLENDING,
    APP_STATUS_WING_HELD,      /* both counters still for the hold time (a hand, or at rest) */
    APP_STATUS_ARM_ON_RELEASE, /* an arm-on-release is pending */
    APP_STATUS_COUNT
} app_status_bit_t;
extern const char app_status_names[APP_STATUS_COUNT][CORE_NAME_LEN];

/* Arm on release (APP_CMD_ARM_ON_RELEASE): what the pending request is doing, or how the last
 * one ended. The firmware arms itself on the first tick a count leaves the hold band after
 * the wing was held (both counts within hold_band_counts for hold_ticks); a hold longer than
 * release_timeout_ticks, a refused arm guard at the release, a lost heartbeat or a DISARM
 * cancels it. */
typedef enum {
    APP_RELEASE_NONE = 0,         /* never requested */
    APP_RELEASE_WAITING,          /* requested, the wing not held yet */
    APP_RELEASE_HELD,             /* the wing is held: arms on its first motion */
    APP_RELEASE_ARMED,            /* armed at the release (done) */
    APP_RELEASE_CANCEL_TIMEOUT,   /* held longer than release_timeout_ticks */
    APP_RELEASE_CANCEL_REFUSED,   /* the arm guard refused at the release (ack-less: see telemetry cond bits) */
    APP_RELEASE_CANCEL_DISARM,    /* a DISARM arrived while waiting */
    APP_RELEASE_CANCEL_HEARTBEAT, /* the ground station fell silent while waiting */
    APP_RELEASE_CANCEL_FAULT,     /* a fault latched while waiting */
    APP_RELEASE_CANCEL_GAINS,     /* the active set at the release is not the one the request named */
    APP_RELEASE_COUNT
} app_release_t;
extern const char app_release_names[APP_RELEASE_COUNT][CORE_NAME_LEN];

typedef struct {
    uint32_t tick;
    float time_s; /* tick / tick_hz */
    uint16_t raw_counts[ENC_COUNT];
    int32_t counts[ENC_COUNT];
    float y[GAINS_N_OUT];   /* h_m, alpha_rad */
    float u_fb_rad;         /* -K x^ */
    float exc_rad;          /* excitation added */
    float beta_cmd_rad;     /* requested: u_fb + exc when armed, 0 otherwise */
    float beta_applied_rad; /* after servo shaping (fed to the observer) */
    float pulse_us;
    uint16_t n_states;
    float xhat[GAINS_MAX_STATES]; /* x^[k+1|k] after this tick's update */
    float innov[GAINS_N_OUT];
    float airspeed_m_s;
    int16_t entry; /* schedule entry in use, -1 none */
    safety_mode_t mode;
    safety_trip_t trip;               /* latched reason in FAULT */
    app_release_t release;            /* arm on release: pending state or how the last ended */
    safety_refusal_t release_refusal; /* APP_RELEASE_CANCEL_REFUSED: why */
    uint32_t cond_mask;               /* safety conditions present, bit per safety_trip_t */
    uint32_t status_bits;             /* bit per app_status_bit_t */
    uint32_t overruns_total;
    uint32_t glitches_total;
    uint32_t trips_total;
    uint32_t cmds_ok;
    uint32_t cmds_rejected;
    uint8_t gains_hash[GAINS_HASH_LEN];
} app_telemetry_t;

typedef struct {
    float tick_hz;
    enc_params_t enc;
    servo_params_t servo;
    safety_params_t safety;
    innov_params_t innov;
    exc_params_t exc;
    ctl_params_t ctl;
    gains_params_t gains;
    uint16_t telemetry_decimation;  /* initial N */
    float airspeed_max_m_s;         /* SET_AIRSPEED accepts 0 .. this */
    int32_t hold_band_counts;       /* a hold: both counts within +- this of the hold's mean */
    uint32_t hold_ticks;            /* ... for this many ticks */
    uint32_t release_timeout_ticks; /* arm on release: a longer hold cancels it */
    int32_t release_counts;         /* a release leaves the band fast: a count moved this many
                                        * over the last APP_HOLD_HISTORY ticks (slower: a hand) */
    uint32_t release_watch_ticks;   /* ... within this many ticks of leaving a hold's band */
    const gains_storage_t *storage; /* NULL = no persistence */
} app_params_t;

typedef struct {
    uint32_t tick; /* monotonic tick counter from the board */
    uint16_t enc_raw_counts[ENC_COUNT];
    uint32_t missed_ticks; /* periods the previous tick overran by (0: on time;
                                        * board_wait_tick()'s return) */
    const app_cmd_t *cmds;
    uint16_t n_cmds; /* <= APP_MAX_CMDS_PER_TICK */
} app_in_t;

typedef struct {
    float pulse_us;       /* servo pulse to latch */
    float beta_rad;       /* applied flap command */
    uint32_t status_bits; /* this tick's app_status_bit_t bits (telemetry: every N) */
    uint32_t cond_mask;   /* this tick's safety conditions */
    bool telemetry_ready; /* tlm holds a new frame */
    app_telemetry_t tlm;
    uint16_t n_acks;
    app_ack_t acks[APP_MAX_CMDS_PER_TICK];
} app_out_t;

typedef struct {
    enc_state_t enc;
    obs_state_t obs;
    ctl_state_t ctl;
    servo_state_t servo;
    exc_state_t exc;
    safety_state_t safety;
    innov_state_t innov;
    gains_state_t gains;
    bool started; /* encoders zeroed at the first tick */
    float airspeed_m_s;
    uint16_t decimation;
    uint16_t tlm_countdown;
    uint32_t cmds_ok, cmds_rejected;
    int16_t obs_entry; /* entry the observer last ran, -1 none */
    /* hold detector: both counts within hold_band_counts of the hold's mean for hold_still ticks */
    float hold_mean[ENC_COUNT];
    uint32_t hold_n;                                /* samples in the mean (capped) */
    int32_t hold_hist[APP_HOLD_HISTORY][ENC_COUNT]; /* the last counts, ring */
    uint16_t hold_hist_i;
    uint32_t hold_still;    /* saturating */
    uint32_t release_watch; /* ticks left to see a release's speed after a hold ended */
    app_release_t release;
    safety_refusal_t release_refusal;
    uint32_t release_held_ticks;          /* ticks of the current hold while a release is pending */
    uint8_t release_hash[GAINS_HASH_LEN]; /* the set the pending ARM_ON_RELEASE named: the release flies only it */
} app_state_t;

/* The physical values of the rig the firmware needs, in the units of the rig model file
 * (gains/models/NAME.toml, keys [encoders], [servo], [limits]; the field name is the key with
 * its table as prefix where needed), then the policy values (gains/policy.toml, one field per
 * [param.NAME], unit in the name; ranges checked when rendered). Rendered by aeroctl.rigcodegen
 * into build/gen/rig_config.h (`static const app_rig_t app_rig_config = {...}`) for builds
 * that compile it in (STM32, tick-cost images, unit tests), and into a `key = value` text
 * form that host programs parse with app_rig_parse(). The core holds no rig or policy value. */
typedef struct {
    char model_name[32];                /* [meta] name, NUL padded */
    uint8_t model_sha256[32];           /* the rig-model hash (aeroctl.rigcodegen.rig_model_hash) */
    float plunge_m_per_count;           /* [encoders] */
    float pitch_counts_per_rev;         /* [encoders] (after x4 decoding) */
    float servo_travel_deg;             /* [servo] travel_deg, +- */
    float servo_rate_limit_rad_per_s;   /* [servo] rate_limit_rad_per_s */
    float servo_command_resolution_deg; /* [servo] command_resolution_deg */
    float servo_pwm_frame_hz;           /* [servo] pwm_frame_hz (board config) */
    float servo_pulse_neutral_us;       /* [servo] pulse_neutral_us */
    float servo_pulse_us_per_deg;       /* [servo] pulse_us_per_deg */
    float plunge_travel_m;              /* [limits] hard stops, +- */
    float pitch_travel_deg;             /* [limits] hard stops, +- */
    float stall_positive_deg;           /* [limits] */
    float stall_negative_deg;           /* [limits] magnitude */
    /* policy (gains/policy.toml) */
    float airspeed_max_m_s;       /* SET_AIRSPEED accepts 0 .. this */
    float plunge_margin_fraction; /* trip this fraction of the travel before the stop */
    float pitch_margin_deg;       /* trip this far before the pitch stop */
    float overrun_limit_periods;  /* whole number */
    float heartbeat_timeout_s;
    float glitch_plunge_speed_m_s; /* one-tick encoder step beyond this is a glitch */
    float glitch_pitch_rate_rad_s;
    float enc_healthy_after_s;
    float innov_plunge_counts; /* innovation monitor thresholds, filter, persistence */
    float innov_pitch_counts;
    float innov_filter_s;
    float innov_persist_s;
    float excite_max_amplitude_deg;
    float gain_blend_s;
    float telemetry_decimation_ticks; /* whole number */
} app_rig_t;

/* Fills p from the rig's physical and policy values. Returns 0, or -1 when a value is not
 * finite/positive or the params made from them are unusable (innov_params_valid: app_step runs
 * the innovation monitor without checking them again; p is then unusable). */
int app_params_from_rig(app_params_t *p, const app_rig_t *rig, float tick_hz, const gains_storage_t *storage);
/* Parses the `key = value` text form (one per line, `#` comments, every field required,
 * unknown keys refused). Returns 0, or -1 with a one-line message in err. */
int app_rig_parse(app_rig_t *rig, const char *text, char *err, size_t errlen);
/* Boot: DISARMED; gains from the newest valid storage slot, else `builtin` (may be NULL), else
 * none (arming refused). Returns 0 if a set is active, or a gains_err_t. */
int app_init(app_state_t *s, const app_params_t *p, const gains_set_t *builtin);
/* One tick. Returns 0, or -1 if more than APP_MAX_CMDS_PER_TICK commands were passed (only
 * the first APP_MAX_CMDS_PER_TICK are handled and acked; the board must queue the rest). */
int app_step(app_state_t *s, const app_params_t *p, const app_in_t *in, app_out_t *out);
/* Whether the next app_step assembles a telemetry frame (out.telemetry_ready), unless a
 * command of that tick changes the decimation. */
static inline bool app_telemetry_due(const app_state_t *s) { return s->tlm_countdown == 0u; }

#endif
