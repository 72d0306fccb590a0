/* Parser of the rig parameters' `key = value` text form (written by aeroctl.rigcodegen) into app_rig_t. */
#include "app.h"

#include <assert.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))

typedef struct {
    char key[40];
    size_t offset; /* of the float field in app_rig_t */
} rig_key_t;

/* Every float field of app_rig_t, by its text-form key (= the field name). */
static const rig_key_t rig_keys[] = {
    {"plunge_m_per_count", offsetof(app_rig_t, plunge_m_per_count)},
    {"pitch_counts_per_rev", offsetof(app_rig_t, pitch_counts_per_rev)},
    {"servo_travel_deg", offsetof(app_rig_t, servo_travel_deg)},
    {"servo_rate_limit_rad_per_s", offsetof(app_rig_t, servo_rate_limit_rad_per_s)},
    {"servo_command_resolution_deg", offsetof(app_rig_t, servo_command_resolution_deg)},
    {"servo_pwm_frame_hz", offsetof(app_rig_t, servo_pwm_frame_hz)},
    {"servo_pulse_neutral_us", offsetof(app_rig_t, servo_pulse_neutral_us)},
    {"servo_pulse_us_per_deg", offsetof(app_rig_t, servo_pulse_us_per_deg)},
    {"plunge_travel_m", offsetof(app_rig_t, plunge_travel_m)},
    {"pitch_travel_deg", offsetof(app_rig_t, pitch_travel_deg)},
    {"stall_positive_deg", offsetof(app_rig_t, stall_positive_deg)},
    {"stall_negative_deg", offsetof(app_rig_t, stall_negative_deg)},
    {"airspeed_max_m_s", offsetof(app_rig_t, airspeed_max_m_s)},
    {"plunge_margin_fraction", offsetof(app_rig_t, plunge_margin_fraction)},
    {"pitch_margin_deg", offsetof(app_rig_t, pitch_margin_deg)},
    {"overrun_limit_periods", offsetof(app_rig_t, overrun_limit_periods)},
    {"heartbeat_timeout_s", offsetof(app_rig_t, heartbeat_timeout_s)},
    {"glitch_plunge_speed_m_s", offsetof(app_rig_t, glitch_plunge_speed_m_s)},
    {"glitch_pitch_rate_rad_s", offsetof(app_rig_t, glitch_pitch_rate_rad_s)},
    {"enc_healthy_after_s", offsetof(app_rig_t, enc_healthy_after_s)},
    {"innov_plunge_counts", offsetof(app_rig_t, innov_plunge_counts)},
    {"innov_pitch_counts", offsetof(app_rig_t, innov_pitch_counts)},
    {"innov_filter_s", offsetof(app_rig_t, innov_filter_s)},
    {"innov_persist_s", offsetof(app_rig_t, innov_persist_s)},
    {"excite_max_amplitude_deg", offsetof(app_rig_t, excite_max_amplitude_deg)},
    {"gain_blend_s", offsetof(app_rig_t, gain_blend_s)},
    {"telemetry_decimation_ticks", offsetof(app_rig_t, telemetry_decimation_ticks)},
};
/* model_name + model_sha256 + the floats: a new app_rig_t field must be added to the table */
static_assert(sizeof(app_rig_t) == 32 + 32 + COUNT_OF(rig_keys) * sizeof(float), "rig key table covers app_rig_t");
static_assert(COUNT_OF(rig_keys) <= 32, "seen is a 32-bit mask");

/* 64 hex digits into 32 bytes; 0, or -1 when v is anything else. */
static int parse_hash(uint8_t out[32], const char *v)
{
    if (strlen(v) != 64) return -1;
    for (size_t i = 0; i < 32; i++) {
        unsigned b = 0;
        for (size_t k = 0; k < 2; k++) {
            char c = v[2 * i + k];
            unsigned d = (c >= '0' && c <= '9') ? (unsigned)(c - '0')
                : (c >= 'a' && c <= 'f')        ? (unsigned)(c - 'a' + 10)
                                                : 16u;
            if (d > 15u) return -1;
            b = b * 16u + d;
        }
        out[i] = (uint8_t)b;
    }
    return 0;
}

static int fail(char *err, size_t errlen, int line, const char *what, const char *key)
{
    if (err && errlen)
        snprintf(err, errlen, "rig parameters line %d: %s%s%s", line, what, key ? ": " : "", key ? key : "");
    return -1;
}

int app_rig_parse(app_rig_t *rig, const char *text, char *err, size_t errlen)
{
    memset(rig, 0, sizeof *rig);
    uint32_t seen = 0;
    int have_name = 0, have_hash = 0;
    int line = 0;
    const char *p = text;
    while (*p) {
        line++;
        const char *end = strchr(p, '\n');
        size_t n = end ? (size_t)(end - p) : strlen(p);
        char buf[160];
        if (n >= sizeof buf) return fail(err, errlen, line, "line too long", NULL);
        memcpy(buf, p, n);
        buf[n] = 0;
        p += n + (end ? 1 : 0);
        char *hash = strchr(buf, '#');
        if (hash) *hash = 0;
        char *s = buf;
        while (*s == ' ' || *s == '\t' || *s == '\r') s++;
        size_t len = strlen(s);
        while (len && (s[len - 1] == ' ' || s[len - 1] == '\t' || s[len - 1] == '\r')) s[--len] = 0;
        if (!len) continue;
        char *eq = strchr(s, '=');
        if (!eq) return fail(err, errlen, line, "want key = value", NULL);
        char *k = s, *v = eq + 1;
        *eq = 0;
        size_t kl = strlen(k);
        while (kl && (k[kl - 1] == ' ' || k[kl - 1] == '\t')) k[--kl] = 0;
        while (*v == ' ' || *v == '\t') v++;
        if (!strcmp(k, "model_name")) {
            if (have_name) return fail(err, errlen, line, "duplicate key", k);
            if (strlen(v) >= sizeof rig->model_name) return fail(err, errlen, line, "name too long", k);
            strcpy(rig->model_name, v);
            have_name = 1;
            continue;
        }
        if (!strcmp(k, "model_sha256")) {
            if (have_hash) return fail(err, errlen, line, "duplicate key", k);
            if (parse_hash(rig->model_sha256, v) != 0)
                return fail(err, errlen, line, "want 64 lower-case hex digits", k);
            have_hash = 1;
            continue;
        }
        size_t i = 0;
        while (i < COUNT_OF(rig_keys) && strcmp(rig_keys[i].key, k)) i++;
        if (i == COUNT_OF(rig_keys)) return fail(err, errlen, line, "unknown key", k);
        if (seen & (1u << i)) return fail(err, errlen, line, "duplicate key", k);
        char *e;
        float f = strtof(v, &e);
        if (e == v || *e || !isfinite(f) || !(f > 0.0f))
            return fail(err, errlen, line, "not a positive finite number", k);
        memcpy((char *)rig + rig_keys[i].offset, &f, sizeof f);
        seen |= 1u << i;
    }
    if (!have_name) return fail(err, errlen, line, "missing key", "model_name");
    if (!have_hash) return fail(err, errlen, line, "missing key", "model_sha256");
    for (size_t i = 0; i < COUNT_OF(rig_keys); i++)
        if (!(seen & (1u << i))) return fail(err, errlen, line, "missing key", rig_keys[i].key);
    return 0;
}
