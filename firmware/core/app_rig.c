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
};
/* model_name + the floats: a new app_rig_t field must be added to the table */
static_assert(sizeof(app_rig_t) == 32 + COUNT_OF(rig_keys) * sizeof(float), "rig key table covers app_rig_t");

static int fail(char *err, size_t errlen, int line, const char *what, const char *key)
{
    if (err && errlen) snprintf(err, errlen, "rig parameters line %d: %s%s%s", line, what, key ? ": " : "", key ? key : "");
    return -1;
}

int app_rig_parse(app_rig_t *rig, const char *text, char *err, size_t errlen)
{
    memset(rig, 0, sizeof *rig);
    uint32_t seen = 0;
    int have_name = 0;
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
        size_t i = 0;
        while (i < COUNT_OF(rig_keys) && strcmp(rig_keys[i].key, k)) i++;
        if (i == COUNT_OF(rig_keys)) return fail(err, errlen, line, "unknown key", k);
        if (seen & (1u << i)) return fail(err, errlen, line, "duplicate key", k);
        char *e;
        float f = strtof(v, &e);
        if (e == v || *e || !isfinite(f) || !(f > 0.0f)) return fail(err, errlen, line, "not a positive finite number", k);
        memcpy((char *)rig + rig_keys[i].offset, &f, sizeof f);
        seen |= 1u << i;
    }
    if (!have_name) return fail(err, errlen, line, "missing key", "model_name");
    for (size_t i = 0; i < COUNT_OF(rig_keys); i++)
        if (!(seen & (1u << i))) return fail(err, errlen, line, "missing key", rig_keys[i].key);
    return 0;
}
