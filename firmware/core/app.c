/* The control tick: encoders, commands, schedule, feedback, safety, servo, observer, telemetry. */
#include "app.h"

#include <assert.h>
#include <math.h>
#include <string.h>

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))
#define DEG         (3.14159265358979f / 180.0f)

const char app_cmd_names[APP_CMD_COUNT][CORE_NAME_LEN] = {
    "none",         "arm",          "disarm",     "set_airspeed", "exc_start",      "exc_stop", "set_decimation",
    "upload_entry", "commit_gains", "save_gains", "heartbeat",    "arm_on_release", "reset",
};
static_assert(COUNT_OF(app_cmd_names) == APP_CMD_COUNT, "cmd names");

const char app_nack_names[APP_NACK_COUNT][CORE_NAME_LEN] = {
    "none",      "unknown_cmd", "bad_arg",    "arm_refused", "not_disarmed",
    "not_armed", "gains",       "no_storage", "busy",        "hash_mismatch",
};
static_assert(COUNT_OF(app_nack_names) == APP_NACK_COUNT, "nack names");

const char app_status_names[APP_STATUS_COUNT][CORE_NAME_LEN] = {
    "enc_unhealthy", "no_gains",   "airspeed_uncovered", "servo_clamped", "servo_rate_limited",
    "servo_neutral", "exc_active", "blending",           "wing_held",     "arm_on_release",
};
static_assert(COUNT_OF(app_status_names) == APP_STATUS_COUNT, "status names");

const char app_release_names[APP_RELEASE_COUNT][CORE_NAME_LEN] = {
    "none",
    "waiting",
    "held",
    "armed",
    "cancelled_hold_timeout",
    "cancelled_refused",
    "cancelled_disarm",
    "cancelled_heartbeat",
    "cancelled_fault",
    "cancelled_gains_changed",
};
static_assert(COUNT_OF(app_release_names) == APP_RELEASE_COUNT, "release names");

int app_params_from_rig(app_params_t *p, const app_rig_t *rig, float tick_hz, const gains_storage_t *storage)
{
    memset(p, 0, sizeof *p);
    const float pos[] = {rig->plunge_m_per_count,
                         rig->pitch_counts_per_rev,
                         rig->servo_travel_deg,
                         rig->servo_rate_limit_rad_per_s,
                         rig->servo_command_resolution_deg,
                         rig->servo_pwm_frame_hz,
                         rig->servo_pulse_neutral_us,
                         rig->servo_pulse_us_per_deg,
                         rig->plunge_travel_m,
                         rig->pitch_travel_deg,
                         rig->stall_positive_deg,
                         rig->stall_negative_deg,
                         tick_hz,
                         rig->airspeed_max_m_s,
                         rig->plunge_margin_fraction,
                         rig->pitch_margin_deg,
                         rig->overrun_limit_periods,
                         rig->heartbeat_timeout_s,
                         rig->glitch_plunge_speed_m_s,
                         rig->glitch_pitch_rate_rad_s,
                         rig->enc_healthy_after_s,
                         rig->innov_plunge_counts,
                         rig->innov_pitch_counts,
                         rig->innov_filter_s,
                         rig->innov_persist_s,
                         rig->excite_max_amplitude_deg,
                         rig->gain_blend_s,
                         rig->telemetry_decimation_ticks};
    for (size_t i = 0; i < COUNT_OF(pos); i++)
        if (!(isfinite(pos[i]) && pos[i] > 0.0f)) return -1;
    const float rad_per_count = 6.28318530717959f / rig->pitch_counts_per_rev;
    /* every value below that becomes an integer must fit it: a float beyond an integer type's
     * range converts to it undefined (C11 6.3.1.4), and the rig text can be hand-edited. Tick
     * counts are kept under 1e9 (11 days at 1 kHz), the 16-bit ones under 65,536, the tick
     * rate in 1 Hz..1 MHz (release_counts divides by it, the policy times multiply it). */
    const float ticks_max = 1e9f;
    if (!(tick_hz >= 1.0f && tick_hz <= 1e6f) || !(rig->overrun_limit_periods < ticks_max) ||
        !(rig->enc_healthy_after_s * tick_hz < ticks_max) || !(rig->heartbeat_timeout_s * tick_hz < ticks_max) ||
        !(rig->innov_persist_s * tick_hz < ticks_max) || !(rig->gain_blend_s * tick_hz < 65536.0f) ||
        !(rig->telemetry_decimation_ticks < 65536.0f) ||
        !(rig->glitch_plunge_speed_m_s / tick_hz / rig->plunge_m_per_count < ticks_max) ||
        !(rig->glitch_pitch_rate_rad_s / tick_hz / rad_per_count < ticks_max))
        return -1;
    p->tick_hz = tick_hz;
    p->enc.m_per_count = rig->plunge_m_per_count;
    p->enc.rad_per_count = rad_per_count;
    /* policy values: gains/policy.toml (what each means, its unit and range) */
    p->enc.glitch_counts[ENC_PLUNGE] = (int32_t)(rig->glitch_plunge_speed_m_s / tick_hz / rig->plunge_m_per_count) + 1;
    p->enc.glitch_counts[ENC_PITCH] = (int32_t)(rig->glitch_pitch_rate_rad_s / tick_hz / rad_per_count) + 1;
    p->enc.healthy_after_ticks = (uint32_t)(rig->enc_healthy_after_s * tick_hz);
    p->servo.travel_rad = rig->servo_travel_deg * DEG;
    p->servo.rate_limit_rad_s = rig->servo_rate_limit_rad_per_s;
    p->servo.quantum_rad = rig->servo_command_resolution_deg * DEG;
    p->servo.tick_hz = tick_hz;
    p->servo.pulse_neutral_us = rig->servo_pulse_neutral_us;
    p->servo.pulse_us_per_deg = rig->servo_pulse_us_per_deg;
    servo_params_derive(&p->servo);
    p->safety.stall_pos_rad = rig->stall_positive_deg * DEG;
    p->safety.stall_neg_rad = rig->stall_negative_deg * DEG;
    p->safety.plunge_travel_m = rig->plunge_travel_m;
    p->safety.plunge_margin_m = rig->plunge_margin_fraction * rig->plunge_travel_m;
    p->safety.pitch_travel_rad = rig->pitch_travel_deg * DEG;
    p->safety.pitch_margin_rad = rig->pitch_margin_deg * DEG;
    p->safety.overrun_limit = (uint32_t)rig->overrun_limit_periods;
    p->safety.heartbeat_timeout_ticks = (uint32_t)(rig->heartbeat_timeout_s * tick_hz);
    /* an innovation of twice the travel means C x^ lies a whole travel beyond the hard stops,
     * which no healthy observer reaches (a release from the stop is one travel) */
    p->safety.innov_max_m = 2.0f * rig->plunge_travel_m;
    p->safety.innov_max_rad = 2.0f * rig->pitch_travel_deg * DEG;
    /* innovation monitor (innov.h): the defaults in the table came from the host-runner
     * scenarios, filtered |innovation| over 8 plunge / 4 pitch counts for 0.1 s while a counter
     * has not changed for 0.1 s; the worst healthy run reached 21 % of the persistence. */
    p->innov.thresh_counts[ENC_PLUNGE] = rig->innov_plunge_counts;
    p->innov.thresh_counts[ENC_PITCH] = rig->innov_pitch_counts;
    p->innov.filter_gain = 1.0f / (rig->innov_filter_s * tick_hz);
    if (p->innov.filter_gain > 1.0f) p->innov.filter_gain = 1.0f;
    p->innov.persist_ticks = (uint32_t)(rig->innov_persist_s * tick_hz);
    if (p->innov.persist_ticks < 1) p->innov.persist_ticks = 1;
    /* policy: "moving" = 8 plunge / 4 pitch counts within 25 ms; a hand bringing
     * the wing to rest creeps a few counts after the pitch stopped, and must not trip */
    p->innov.move_ticks = (uint32_t)(0.025f * tick_hz);
    if (p->innov.move_ticks < 1) p->innov.move_ticks = 1;
    /* policy: "swinging" = a reversal of thresh counts within 0.2 s (innov.h): a free wing's
     * modes (2-6 Hz on nata-1997) reverse both counts every 0.08-0.25 s; a hand pushing the
     * wing moves an axis one way for the whole ramp (0.05-1 s) and creeps after it */
    p->innov.reverse_ticks = (uint32_t)(0.2f * tick_hz);
    if (p->innov.reverse_ticks < 1) p->innov.reverse_ticks = 1;
    /* ... for 50 ms at least: a wing let go while a hand moved it swings back at once, and the
     * count the hand held still takes some ms to start (innov.h) */
    p->innov.swing_min_ticks = (uint32_t)(0.05f * tick_hz);
    p->exc.tick_hz = tick_hz;
    p->exc.max_amplitude_rad = rig->excite_max_amplitude_deg * DEG;
    p->ctl.blend_ticks = (uint16_t)(rig->gain_blend_s * tick_hz);
    p->gains.tick_hz = tick_hz;
    p->telemetry_decimation = (uint16_t)rig->telemetry_decimation_ticks;
    p->airspeed_max_m_s = rig->airspeed_max_m_s;
    /* policy: a hold is both counts within +-5 counts of the hold's mean (50 um, 0.18 deg on
     * nata-1997) for 0.2 s: a free wing at its slowest turning point stays in that band for a
     * few ticks only; a hand, or a wing at rest, for as long as it lasts; encoder noise of one
     * count rms leaves it once in ~10^6 samples. A released wing leaves it within ~3 ms of the
     * release from 10 mm. A hold over 60 s cancels an arm on release (the operator walked away). */
    p->hold_band_counts = 5;
    p->hold_ticks = (uint32_t)(0.2f * tick_hz);
    if (p->hold_ticks < 1) p->hold_ticks = 1;
    p->release_timeout_ticks = (uint32_t)(60.0f * tick_hz);
    /* policy: a release moves a count 4 or more over 8 ticks (0.5 counts/ms: 5 mm/s plunge,
     * 0.018 deg/ms pitch at 1 kHz); a wing released from 2 mm at 16 m/s does so ~12 ms after
     * the release, a hand easing the wing into place (0.35 mm/s at the end of the host build's
     * pre-roll ramp) 15 times slower: that only restarts the hold */
    p->release_counts = (int32_t)(4.0f * 1000.0f / tick_hz + 0.5f);
    if (p->release_counts < 1) p->release_counts = 1;
    /* policy: the release's speed may come after the band is left, for 0.1 s: a wing released
     * from a small pitch angle at low airspeed accelerates at ~4.6 rad/s^2 (the pitch spring
     * alone), leaves the band 37 ms after the release and reaches release_counts' speed 31 ms
     * later; a hand easing the wing (0.1 counts/ms in the unit test) never reaches it */
    p->release_watch_ticks = (uint32_t)(0.1f * tick_hz);
    p->storage = storage;
    /* the tick runs the monitor unchecked (innov_update): a rig whose values overflow the
     * filter gain to 0 (innov_filter_s * tick_hz beyond the float range) is refused here */
    if (!innov_params_valid(&p->innov)) return -1;
    return 0;
}

int app_init(app_state_t *s, const app_params_t *p, const gains_set_t *builtin)
{
    memset(s, 0, sizeof *s);
    obs_init(&s->obs);
    ctl_init(&s->ctl);
    servo_init(&s->servo);
    exc_init(&s->exc);
    safety_init(&s->safety);
    innov_init(&s->innov);
    gains_init(&s->gains);
    s->started = false;
    s->airspeed_m_s = 0.0f;
    s->decimation = p->telemetry_decimation ? p->telemetry_decimation : 1;
    s->tlm_countdown = 0;
    s->obs_entry = -1;
    s->release = APP_RELEASE_NONE;
    s->release_refusal = SAFETY_REFUSE_NONE;
    int rc = GAINS_ERR_NO_VALID_SLOT;
    if (p->storage) rc = gains_load(&s->gains, &p->gains, p->storage);
    if (rc != GAINS_OK && builtin) rc = gains_install(&s->gains, &p->gains, builtin);
    return rc;
}

static bool gains_loaded(const app_state_t *s) { return gains_active(&s->gains)->n_entries > 0; }

typedef struct {
    safety_event_t event;
    int event_ack;           /* index into out->acks of the arm/disarm/reset, -1 none */
    const uint8_t *arm_hash; /* the set an ARM (or the arm at a release) named */
    bool invalid;
    bool heartbeat;
    bool release_request;        /* an accepted ARM_ON_RELEASE */
    int release_ack;             /* its index into out->acks */
    const uint8_t *release_hash; /* the set it named */
} cmd_summary_t;

static void ack_fill(app_ack_t *a, const app_cmd_t *c, bool ok, app_nack_t reason, int32_t detail)
{
    memset(a, 0, sizeof *a);
    a->seq = c->seq;
    a->kind = c->kind;
    a->ok = ok;
    a->reason = reason;
    a->detail = detail;
}

static void handle_cmd(app_state_t *s, const app_params_t *p, const app_cmd_t *c, app_ack_t *a, int ack_index,
                       cmd_summary_t *sum)
{
    bool armed = s->safety.mode == SAFETY_ARMED;
    ack_fill(a, c, true, APP_NACK_NONE, 0);
    switch (c->kind) {
    case APP_CMD_ARM:
    case APP_CMD_DISARM:
    case APP_CMD_RESET:
        if (sum->event != SAFETY_EV_NONE) {
            ack_fill(a, c, false, APP_NACK_BUSY, 0);
            break;
        }
        sum->event = c->kind == APP_CMD_ARM ? SAFETY_EV_ARM
            : c->kind == APP_CMD_DISARM     ? SAFETY_EV_DISARM
                                            : SAFETY_EV_RESET;
        sum->event_ack = ack_index; /* completed after safety_step */
        sum->arm_hash = c->kind == APP_CMD_ARM ? c->arg.arm_hash : NULL;
        break;
    case APP_CMD_ARM_ON_RELEASE: {
        /* the guards that cannot change by a release are checked now, the rest at the release */
        const gains_set_t *set = gains_active(&s->gains);
        if (s->safety.mode != SAFETY_DISARMED) {
            ack_fill(a, c, false, APP_NACK_NOT_DISARMED, 0);
        } else if (!enc_healthy(&s->enc, &p->enc)) {
            ack_fill(a, c, false, APP_NACK_ARM_REFUSED, SAFETY_REFUSE_ENC_UNHEALTHY);
        } else if (!gains_loaded(s)) {
            ack_fill(a, c, false, APP_NACK_ARM_REFUSED, SAFETY_REFUSE_NO_GAINS);
        } else if (gains_set_find(set, s->airspeed_m_s) < 0) {
            ack_fill(a, c, false, APP_NACK_ARM_REFUSED, SAFETY_REFUSE_AIRSPEED_UNCOVERED);
        } else {
            sum->release_request = true;
            sum->release_ack = ack_index;
            sum->release_hash = c->arg.arm_hash;
        }
        break;
    }
    case APP_CMD_SET_AIRSPEED: {
        float v = c->arg.airspeed_m_s;
        if (!isfinite(v) || v < 0.0f || v > p->airspeed_max_m_s) {
            ack_fill(a, c, false, APP_NACK_BAD_ARG, 0);
            sum->invalid = true;
        } else if (armed && gains_set_find(gains_active(&s->gains), v) < 0) {
            /* armed with no design for this airspeed: the loop would be wrong, so it trips */
            ack_fill(a, c, false, APP_NACK_BAD_ARG, SAFETY_REFUSE_AIRSPEED_UNCOVERED);
            sum->invalid = true;
        } else {
            s->airspeed_m_s = v;
        }
        break;
    }
    case APP_CMD_EXC_START:
        if (!armed) {
            ack_fill(a, c, false, APP_NACK_NOT_ARMED, 0);
        } else if (exc_start(&s->exc, &p->exc, &c->arg.exc) != 0) {
            ack_fill(a, c, false, APP_NACK_BAD_ARG, 0);
            sum->invalid = true;
        }
        break;
    case APP_CMD_EXC_STOP: exc_stop(&s->exc); break;
    case APP_CMD_SET_DECIMATION:
        if (c->arg.decimation < 1) {
            ack_fill(a, c, false, APP_NACK_BAD_ARG, 0);
            sum->invalid = true;
        } else {
            s->decimation = c->arg.decimation;
            s->tlm_countdown = 0;
        }
        break;
    case APP_CMD_UPLOAD_ENTRY: {
        const app_upload_t *u = &c->arg.upload;
        if (s->safety.mode != SAFETY_DISARMED) {
            /* validating an entry is milliseconds of work on the target: never in a flying tick */
            ack_fill(a, c, false, APP_NACK_NOT_DISARMED, 0);
            break;
        }
        if (!u->entry) {
            ack_fill(a, c, false, APP_NACK_BAD_ARG, 0);
            sum->invalid = true;
            break;
        }
        int rc = gains_stage_entry(&s->gains, &p->gains, u->index, u->n_entries, u->set_name, u->set_hash, u->entry);
        if (rc) ack_fill(a, c, false, APP_NACK_GAINS, rc);
        break;
    }
    case APP_CMD_COMMIT_GAINS: {
        if (s->safety.mode != SAFETY_DISARMED) {
            ack_fill(a, c, false, APP_NACK_NOT_DISARMED, 0);
            break;
        }
        int rc = gains_commit(&s->gains, &p->gains, 0);
        if (rc) {
            ack_fill(a, c, false, APP_NACK_GAINS, rc);
        } else {
            /* new set, new state contract: start the estimate over */
            obs_init(&s->obs);
            ctl_init(&s->ctl);
            s->obs_entry = -1;
        }
        break;
    }
    case APP_CMD_SAVE_GAINS: {
        if (s->safety.mode != SAFETY_DISARMED) {
            ack_fill(a, c, false, APP_NACK_NOT_DISARMED, 0);
        } else if (!p->storage) {
            ack_fill(a, c, false, APP_NACK_NO_STORAGE, 0);
        } else {
            int rc = gains_save(&s->gains, p->storage);
            if (rc) ack_fill(a, c, false, APP_NACK_GAINS, rc);
        }
        break;
    }
    case APP_CMD_HEARTBEAT: break;
    case APP_CMD_NONE:
    case APP_CMD_COUNT:
    default:
        ack_fill(a, c, false, APP_NACK_UNKNOWN_CMD, 0);
        sum->invalid = true;
        break;
    }
    if (!sum->invalid || a->ok) sum->heartbeat = true;
}

static uint32_t sat_inc_u32(uint32_t v) { return v == UINT32_MAX ? v : v + 1u; }

/* The hold detector. Returns true when a count left the band around the hold's mean this tick
 * fast, as a released wing does (it moved release_counts or more over the last
 * APP_HOLD_HISTORY ticks), or moves that fast within release_watch_ticks of leaving a hold's
 * band (a release from a small angle at low airspeed accelerates slowly); leaving it slowly
 * and staying slow is a hand moving the wing, and leaving it either way restarts the hold there.
 * The reference is the running mean of the hold (capped at 256 samples), not its first count,
 * so encoder noise of a count or so does not end a hold. */
static bool hold_step(app_state_t *s, const app_params_t *p, const int32_t counts[ENC_COUNT])
{
    const bool was_held = s->hold_still >= p->hold_ticks;
    bool in_band = s->hold_n > 0;
    for (int i = 0; i < ENC_COUNT && in_band; i++) {
        float d = (float)counts[i] - s->hold_mean[i];
        if (!(fabsf(d) <= (float)p->hold_band_counts)) in_band = false;
    }
    /* the release's speed is only asked for when a hold's band is left or being watched: most
     * ticks (held in the band, or a free wing) skip it */
    bool fast = false;
    if ((was_held && !in_band) || s->release_watch > 0) {
        const int32_t *old = s->hold_hist[s->hold_hist_i]; /* APP_HOLD_HISTORY ticks ago */
        for (int i = 0; i < ENC_COUNT; i++) {
            /* no overflow: a count moves at most 2^15 a tick (enc.h, a 16-bit delta), so two
             * APP_HOLD_HISTORY ticks apart they differ by under 2^19, saturated or not */
            int32_t d = counts[i] - old[i];
            if (d >= p->release_counts || -d >= p->release_counts) fast = true;
        }
    }
    for (int i = 0; i < ENC_COUNT; i++) s->hold_hist[s->hold_hist_i][i] = counts[i];
    s->hold_hist_i = (uint16_t)((s->hold_hist_i + 1u) % APP_HOLD_HISTORY);
    if (in_band) {
        s->hold_still = sat_inc_u32(s->hold_still);
        if (s->hold_n < 256u) s->hold_n++;
        for (int i = 0; i < ENC_COUNT; i++) s->hold_mean[i] += ((float)counts[i] - s->hold_mean[i]) / (float)s->hold_n;
    } else {
        for (int i = 0; i < ENC_COUNT; i++) s->hold_mean[i] = (float)counts[i];
        s->hold_n = 1;
        s->hold_still = 0;
    }
    if (was_held && !in_band) {
        if (fast) return true;
        s->release_watch = p->release_watch_ticks;
        return false;
    }
    if (s->release_watch > 0) {
        s->release_watch--;
        if (fast) {
            s->release_watch = 0;
            return true;
        }
    }
    return false;
}

static bool release_pending(const app_state_t *s)
{
    return s->release == APP_RELEASE_WAITING || s->release == APP_RELEASE_HELD;
}

static void release_cancel(app_state_t *s, app_release_t why)
{
    if (release_pending(s)) s->release = why;
}

/* Arm on release, before the safety step: a new request, the hold, the timeouts, and at the
 * first motion after a hold an ARM event for this tick. Returns true when it raised the event. */
static bool release_before_safety(app_state_t *s, const app_params_t *p, cmd_summary_t *sum, app_out_t *out, bool held,
                                  bool released)
{
    if (sum->release_request) {
        /* the set it names must be the active one after this tick's commits (as for an ARM);
         * the release checks it again, so a COMMIT while waiting does not fly another set */
        if (!sum->release_hash || memcmp(sum->release_hash, gains_active(&s->gains)->hash, GAINS_HASH_LEN) != 0) {
            app_ack_t *a = &out->acks[sum->release_ack];
            a->ok = false;
            a->reason = APP_NACK_HASH_MISMATCH;
            a->detail = 0;
            return false;
        }
        memcpy(s->release_hash, sum->release_hash, GAINS_HASH_LEN);
        s->release = held ? APP_RELEASE_HELD : APP_RELEASE_WAITING;
        s->release_refusal = SAFETY_REFUSE_NONE;
        s->release_held_ticks = 0;
        return false;
    }
    if (!release_pending(s)) return false;
    if (s->safety.mode == SAFETY_ARMED) { /* armed by hand meanwhile */
        s->release = APP_RELEASE_NONE;
        return false;
    }
    if (sum->event == SAFETY_EV_DISARM || s->safety.mode != SAFETY_DISARMED) {
        release_cancel(s, s->safety.mode == SAFETY_FAULT ? APP_RELEASE_CANCEL_FAULT : APP_RELEASE_CANCEL_DISARM);
        return false;
    }
    if (s->safety.ticks_since_heartbeat > p->safety.heartbeat_timeout_ticks) {
        release_cancel(s, APP_RELEASE_CANCEL_HEARTBEAT);
        return false;
    }
    if (held) {
        s->release = APP_RELEASE_HELD;
        s->release_held_ticks = sat_inc_u32(s->release_held_ticks);
        if (s->release_held_ticks > p->release_timeout_ticks) release_cancel(s, APP_RELEASE_CANCEL_TIMEOUT);
        return false;
    }
    if (s->release == APP_RELEASE_HELD && released && sum->event == SAFETY_EV_NONE) {
        sum->event = SAFETY_EV_ARM;
        sum->arm_hash = s->release_hash; /* checked at the point of arming like an ARM's */
        return true;
    }
    return false;
}

static void release_after_safety(app_state_t *s, bool auto_arm, const safety_out_t *so)
{
    if (auto_arm) {
        if (so->event_accepted) {
            s->release = APP_RELEASE_ARMED;
        } else {
            s->release = APP_RELEASE_CANCEL_REFUSED;
            s->release_refusal = so->refusal;
        }
    } else if (so->mode == SAFETY_FAULT) {
        release_cancel(s, APP_RELEASE_CANCEL_FAULT);
    }
}

/* The observer's start (obs.h obs_start: measured positions, zero rates and lags) when it starts
 * running (entering the schedule's coverage) and on every tick the wing is held while disarmed,
 * so that at a release (arm on release) or an arm while held the predictor starts from the
 * true held state instead of an estimate the hand corrupted; a free wing keeps its running
 * estimate across an arm (it has tracked the motion with the flap the servo really applied).
 * Armed, it is never re-seeded: a decayed wing still oscillating by a few counts looks
 * "held" to the detector, and zeroing its rates there left it undamped (an LCO the size of
 * the hold band, in the 16 m/s scenarios); a hand on an armed wing is left to the observer. */
static void observer_update(app_state_t *s, const gains_set_t *set, int entry, const float y[GAINS_N_OUT],
                            float beta_applied_rad, bool held)
{
    if (entry < 0) {
        s->obs_entry = -1;
        return;
    }
    const gains_entry_t *e = &set->entry[entry];
    if (s->obs_entry < 0 || (held && s->safety.mode != SAFETY_ARMED)) (void)obs_start(&s->obs, e, y);
    obs_step(&s->obs, e, y, beta_applied_rad);
    s->obs_entry = (int16_t)entry;
}

/* The threshold of the first limit condition present (for a refusal's text), 0 none. */
static float first_limit(const safety_params_t *p, uint32_t cond, float alpha_rad)
{
    if (cond & (1u << SAFETY_TRIP_STALL)) return alpha_rad < 0.0f ? -p->stall_neg_rad : p->stall_pos_rad;
    if (cond & (1u << SAFETY_TRIP_PLUNGE_TRAVEL)) return p->plunge_travel_m - p->plunge_margin_m;
    if (cond & (1u << SAFETY_TRIP_PITCH_TRAVEL)) return p->pitch_travel_rad - p->pitch_margin_rad;
    return 0.0f;
}

int app_step(app_state_t *s, const app_params_t *p, const app_in_t *in, app_out_t *out)
{
    int rc = 0;
    enc_in_t ei = {{in->enc_raw_counts[ENC_PLUNGE], in->enc_raw_counts[ENC_PITCH]}};
    if (!s->started) {
        enc_init(&s->enc, &ei);
        s->started = true;
    }
    enc_out_t eo;
    enc_step(&s->enc, &p->enc, &ei, &eo);
    const float y[GAINS_N_OUT] = {eo.h_m, eo.alpha_rad};
    const bool released = hold_step(s, p, eo.counts);
    const bool held = s->hold_still >= p->hold_ticks;

    /* commands */
    cmd_summary_t sum = {SAFETY_EV_NONE, -1, NULL, false, false, false, -1, NULL};
    uint16_t n = in->n_cmds;
    if (n > APP_MAX_CMDS_PER_TICK) {
        n = APP_MAX_CMDS_PER_TICK;
        rc = -1;
    }
    if (!in->cmds) n = 0;
    for (uint16_t i = 0; i < n; i++) handle_cmd(s, p, &in->cmds[i], &out->acks[i], (int)i, &sum);
    out->n_acks = n;
    const bool auto_arm = release_before_safety(s, p, &sum, out, held, released);

    /* schedule and feedback from x^[k|k-1] */
    const gains_set_t *set = gains_active(&s->gains);
    bool have_gains = gains_loaded(s);
    int entry = have_gains ? ctl_select(&s->ctl, &p->ctl, set, s->airspeed_m_s) : -1;
    if (entry < 0) ctl_init(&s->ctl);
    ctl_out_t co = {0.0f, 1.0f, -1};
    ctl_step(&s->ctl, &p->ctl, set, &s->obs, &co);

    /* innovation monitor, only while armed (disarmed, the hand holding the wing before a release
     * is a real force the model lacks, and nothing moves the flap anyway). It sees the
     * innovation of the previous tick's observer step (one tick late) with this tick's counts.
     * Both numeric builds: obs.innov is float; in the fixed build it is the Q(q.y) innovation
     * dequantised exactly (ldexpf of an int32: 24-bit mantissa, relative error <= 2^-24, far
     * below a count), divided by the encoder scale here, so the check itself is float. */
    bool sensor_bad = false;
    if (s->safety.mode == SAFETY_ARMED && s->obs_entry >= 0) {
        innov_in_t ii = {{s->obs.innov[0] / p->enc.m_per_count, s->obs.innov[1] / p->enc.rad_per_count},
                         {eo.counts[ENC_PLUNGE], eo.counts[ENC_PITCH]}};
        innov_out_t io;
        innov_update(&s->innov, &p->innov, &ii, &io); /* params checked in app_params_from_rig */
        sensor_bad = io.inconsistent;
    } else {
        innov_init(&s->innov);
    }

    /* The point of arming: an ARM flies only the set it named. Checked here, after every command
     * of the tick (a COMMIT in the same tick, before or after the ARM, has swapped the set by
     * now), not when the ARM was decoded (ARM(A) + COMMIT(B) armed on B). */
    bool arm_hash_refused = false;
    if (sum.event == SAFETY_EV_ARM &&
        (!sum.arm_hash || memcmp(sum.arm_hash, gains_active(&s->gains)->hash, GAINS_HASH_LEN) != 0)) {
        arm_hash_refused = true;
        sum.event = SAFETY_EV_NONE;
    }

    /* The estimate that flies this tick (x^[k|k-1]) and the feedback from it: a NaN or a
     * saturated estimate, or an innovation beyond the bound (a diverging observer), trips with
     * its own reason while armed (it became a neutral flap, or +32 deg in the fixed build); disarmed, the estimate is restarted so it never stays broken. */
    bool est_bad = false;
    float innov_m = 0.0f, innov_rad = 0.0f;
    if (s->obs_entry >= 0 && s->obs_entry < (int16_t)set->n_entries) {
        est_bad = !obs_estimate_valid(&s->obs, &set->entry[s->obs_entry]) || !isfinite(co.u_rad);
        innov_m = s->obs.innov[0];
        innov_rad = s->obs.innov[1];
    }
    if (s->safety.mode != SAFETY_ARMED &&
        (est_bad || !(fabsf(innov_m) < p->safety.innov_max_m) || !(fabsf(innov_rad) < p->safety.innov_max_rad))) {
        obs_init(&s->obs);
        s->obs_entry = -1;
        est_bad = false;
        innov_m = innov_rad = 0.0f;
        if (!isfinite(co.u_rad)) co.u_rad = 0.0f;
    }

    /* safety */
    safety_in_t si = {
        .h_m = eo.h_m,
        .alpha_rad = eo.alpha_rad,
        .enc_glitch = eo.glitch,
        .enc_healthy = enc_healthy(&s->enc, &p->enc),
        .missed_ticks = in->missed_ticks,
        .heartbeat = sum.heartbeat,
        .invalid_cmd = sum.invalid,
        .sensor_inconsistent = sensor_bad,
        .estimate_invalid = est_bad,
        .innov_m = innov_m,
        .innov_rad = innov_rad,
        .event = sum.event,
        .gains_valid = have_gains,
        .airspeed_covered = entry >= 0,
        .servo_neutral = servo_at_neutral(&s->servo),
    };
    safety_out_t so;
    safety_step(&s->safety, &p->safety, &si, &so);
    if (auto_arm && arm_hash_refused) {
        release_cancel(s, APP_RELEASE_CANCEL_GAINS);
    } else {
        release_after_safety(s, auto_arm, &so);
    }
    if (arm_hash_refused && sum.event_ack >= 0) {
        app_ack_t *a = &out->acks[sum.event_ack];
        a->ok = false;
        a->reason = APP_NACK_HASH_MISMATCH;
        a->detail = 0;
    } else if (sum.event_ack >= 0 && !so.event_accepted) {
        app_ack_t *a = &out->acks[sum.event_ack];
        a->ok = false;
        a->reason = APP_NACK_ARM_REFUSED;
        a->detail = (int32_t)so.refusal;
    }

    /* servo: follows u only when armed; otherwise a rate-limited return to neutral, because the
     * physical servo cannot move faster anyway and the observer then sees the true flap */
    float exc = 0.0f;
    float req = 0.0f;
    if (so.mode == SAFETY_ARMED) {
        exc = s->exc.active ? exc_step(&s->exc, &p->exc) : 0.0f; /* exc_step's own answer when inactive */
        req = co.u_rad + exc;
    } else {
        exc_stop(&s->exc);
    }
    servo_in_t vi = {req};
    servo_out_t vo;
    servo_step(&s->servo, &p->servo, &vi, &vo);
    out->pulse_us = vo.pulse_us;
    out->beta_rad = vo.beta_rad;

    /* observer x^[k+1|k] with the applied command */
    observer_update(s, set, entry, y, vo.beta_rad, held);

    /* acks echo the state after this tick */
    for (uint16_t i = 0; i < out->n_acks; i++) {
        app_ack_t *a = &out->acks[i];
        a->mode = s->safety.mode;
        a->trip = s->safety.trip;
        a->cond_mask = so.cond_mask;
        a->h_m = eo.h_m;
        a->alpha_rad = eo.alpha_rad;
        a->limit = first_limit(&p->safety, so.cond_mask, eo.alpha_rad);
        a->staged_count = s->gains.staged_count;
        memcpy(a->gains_hash, gains_active(&s->gains)->hash, GAINS_HASH_LEN);
        if (a->ok)
            s->cmds_ok++;
        else
            s->cmds_rejected++;
    }

    uint32_t st = 0;
    if (!si.enc_healthy) st |= 1u << APP_STATUS_ENC_UNHEALTHY;
    if (!have_gains) st |= 1u << APP_STATUS_NO_GAINS;
    if (entry < 0) st |= 1u << APP_STATUS_AIRSPEED_UNCOVERED;
    if (vo.clamped) st |= 1u << APP_STATUS_SERVO_CLAMPED;
    if (vo.rate_limited) st |= 1u << APP_STATUS_SERVO_RATE_LIMITED;
    if (servo_at_neutral(&s->servo)) st |= 1u << APP_STATUS_SERVO_NEUTRAL;
    if (s->exc.active) st |= 1u << APP_STATUS_EXC_ACTIVE;
    if (co.blend_w < 1.0f) st |= 1u << APP_STATUS_BLENDING;
    if (held) st |= 1u << APP_STATUS_WING_HELD;
    if (release_pending(s)) st |= 1u << APP_STATUS_ARM_ON_RELEASE;
    out->status_bits = st;
    out->cond_mask = so.cond_mask;

    /* telemetry every `decimation` ticks */
    out->telemetry_ready = false;
    if (s->tlm_countdown == 0) {
        s->tlm_countdown = s->decimation;
        app_telemetry_t *t = &out->tlm;
        memset(t, 0, sizeof *t);
        set = gains_active(&s->gains);
        t->tick = in->tick;
        t->time_s = (float)in->tick / p->tick_hz;
        t->raw_counts[0] = ei.raw_counts[0];
        t->raw_counts[1] = ei.raw_counts[1];
        t->counts[0] = eo.counts[0];
        t->counts[1] = eo.counts[1];
        t->y[0] = y[0];
        t->y[1] = y[1];
        t->u_fb_rad = co.u_rad;
        t->exc_rad = exc;
        t->beta_cmd_rad = req;
        t->beta_applied_rad = vo.beta_rad;
        t->pulse_us = vo.pulse_us;
        t->n_states = entry >= 0 ? set->entry[entry].n_states : 0;
        if (entry >= 0) obs_xhat(&s->obs, &set->entry[entry], t->xhat);
        t->innov[0] = s->obs.innov[0];
        t->innov[1] = s->obs.innov[1];
        t->airspeed_m_s = s->airspeed_m_s;
        t->entry = (int16_t)entry;
        t->mode = s->safety.mode;
        t->trip = s->safety.trip;
        t->release = s->release;
        t->release_refusal = s->release_refusal;
        t->cond_mask = so.cond_mask;
        t->status_bits = st;
        t->overruns_total = s->safety.overruns_total;
        t->glitches_total = s->enc.glitch_total;
        t->trips_total = s->safety.trips_total;
        t->cmds_ok = s->cmds_ok;
        t->cmds_rejected = s->cmds_rejected;
        memcpy(t->gains_hash, set->hash, GAINS_HASH_LEN);
        out->telemetry_ready = true;
    }
    s->tlm_countdown--;
    return rc;
}
