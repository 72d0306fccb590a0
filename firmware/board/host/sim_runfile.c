/* sim_runfile.c: the runner's run-file writer; the column table is the one definition of the
 * file's columns (sim_runfile.h). */
#define _POSIX_C_SOURCE 200809L
#include "sim_runfile.h"

#include <assert.h>
#include <errno.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "host_glue.h"
#include "safety.h"

typedef enum { COL_F8, COL_U4, COL_I4, COL_U2, COL_U1 } col_type_t;
static const char *const col_type_names[] = {"f8", "u4", "i4", "u2", "u1"};
static const size_t col_type_bytes[] = {8, 4, 4, 2, 1};

static const char *const XNAMES[PLANT_N_STATES] = {
    "h_m",     "alpha_rad",   "beta_rad",   "h_dot_m_s", "alpha_dot_rad_s", "beta_dot_rad_s",
    "zeta_h1", "zeta_alpha1", "zeta_beta1", "zeta_h2",   "zeta_alpha2",     "zeta_beta2"};
static const char *const ENC_NAMES[PLANT_ENC_COUNT] = {"enc_h_counts", "enc_alpha_counts"};
static const char *const Y_NAMES[2] = {"y_h_m", "y_alpha_rad"};

/* Where a column's value is: a field of the record (sim_row_t, already of the file type) or of
 * the telemetry (app_telemetry_t), converted to the file type: float -> f8, int16 -> i4, an enum
 * (an int) -> u1; uint16/uint32 as they are. */
typedef enum { FROM_ROW, FROM_F4, FROM_U2, FROM_I2, FROM_U4, FROM_ENUM } col_from_t;
static const size_t col_from_bytes[] = {0, 4, 2, 2, 4, sizeof(int)};
static_assert(sizeof(safety_mode_t) == sizeof(int) && sizeof(safety_trip_t) == sizeof(int),
              "telemetry enums are read as int");

/* A column, or a run of `count` columns over an array field (names from `names`, or
 * "<name><i>" when names is NULL; count 0 = the run's n_xhat). */
typedef struct {
    const char *name;
    col_type_t type;
    col_from_t from;
    size_t offset; /* in sim_row_t (FROM_ROW) or app_telemetry_t */
    int count;
    const char *const *names;
} col_t;

#define ROW(field, type)                                                                                               \
    {                                                                                                                  \
#field, type, FROM_ROW, offsetof(sim_row_t, field), 1, NULL                                                    \
    }
#define TLM(name, field, type, from)                                                                                   \
    {                                                                                                                  \
        name, type, from, offsetof(app_telemetry_t, field), 1, NULL                                                    \
    }
static const col_t COLUMNS[] = {
    ROW(t_s, COL_F8),
    TLM("tick", tick, COL_U4, FROM_U4),
    ROW(U_mps, COL_F8),
    {"x", COL_F8, FROM_ROW, offsetof(sim_row_t, x), PLANT_N_STATES, XNAMES},
    {"enc", COL_U2, FROM_U2, offsetof(app_telemetry_t, raw_counts), PLANT_ENC_COUNT, ENC_NAMES},
    {"y", COL_F8, FROM_F4, offsetof(app_telemetry_t, y), 2, Y_NAMES},
    TLM("flap_fb_rad", u_fb_rad, COL_F8, FROM_F4),
    TLM("flap_exc_rad", exc_rad, COL_F8, FROM_F4),
    TLM("flap_cmd_rad", beta_cmd_rad, COL_F8, FROM_F4),
    TLM("flap_applied_rad", beta_applied_rad, COL_F8, FROM_F4),
    TLM("pulse_us", pulse_us, COL_F8, FROM_F4),
    ROW(servo_latched_rad, COL_F8),
    {"xhat_", COL_F8, FROM_ROW, offsetof(sim_row_t, xhat), 0, NULL},
    TLM("safety_state", mode, COL_U1, FROM_ENUM),
    TLM("trip_reason", trip, COL_U1, FROM_ENUM),
    TLM("entry", entry, COL_I4, FROM_I2),
    TLM("status_bits", status_bits, COL_U4, FROM_U4),
    TLM("cond_mask", cond_mask, COL_U4, FROM_U4),
    TLM("overruns_total", overruns_total, COL_U4, FROM_U4),
    TLM("glitches_total", glitches_total, COL_U4, FROM_U4),
    ROW(plant_flags, COL_U4),
    ROW(stall, COL_U1),
    ROW(stop, COL_U1),
};
#undef ROW
#undef TLM
#define N_COLUMNS (sizeof COLUMNS / sizeof COLUMNS[0])

static int col_count(const col_t *c, int n_xhat) { return c->count ? c->count : n_xhat; }

void sim_json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; s && *s; s++) {
        if (*s == '"' || *s == '\\') fputc('\\', f);
        if ((unsigned char)*s < 0x20)
            fprintf(f, "\\u%04x", *s);
        else
            fputc(*s, f);
    }
    fputc('"', f);
}

void sim_runfile_columns(FILE *m, int n_xhat)
{
    fprintf(m, "[");
    const char *sep = "";
    for (size_t i = 0; i < N_COLUMNS; i++) {
        const col_t *c = &COLUMNS[i];
        for (int k = 0; k < col_count(c, n_xhat); k++) {
            if (c->count == 1)
                fprintf(m, "%s[\"%s\",\"%s\"]", sep, c->name, col_type_names[c->type]);
            else if (c->names)
                fprintf(m, "%s[\"%s\",\"%s\"]", sep, c->names[k], col_type_names[c->type]);
            else
                fprintf(m, "%s[\"%s%d\",\"%s\"]", sep, c->name, k, col_type_names[c->type]);
            sep = ",";
        }
    }
    fprintf(m, "]");
}

static void write_columns(FILE *m, int n_xhat)
{
    fprintf(m, "{\"columns\": ");
    sim_runfile_columns(m, n_xhat);
}

static void write_meta(FILE *m, const sim_opts_t *o, int n_xhat, const char *gain_name)
{
    fprintf(m, ", \"meta\": {\"runner\": \"aeroctl-sim\", \"model\": ");
    sim_json_str(m, o->model);
    fprintf(m, ", \"gains\": ");
    sim_json_str(m, o->gains ? o->gains : "");
    fprintf(m, ", \"gain_set_name\": ");
    sim_json_str(m, gain_name);
    fprintf(m,
            ", \"open_loop\": %s, \"tick_hz\": %.17g, \"substeps\": %d, \"rk4_stages\": %s, \"servo_hz\": %.17g,"
            " \"duration_s\": %.17g, \"preroll_s\": %.17g, \"ic\": [%.17g, %.17g],"
            " \"cam\": \"%s\", \"friction\": \"%s\", \"hard_stops\": %s, \"n_xhat\": %d,"
            " \"fault_state_code\": %d, \"trip_reasons\": {",
            o->open_loop ? "true" : "false", o->tick_hz, o->substeps, o->rk4_stages ? "true" : "false", o->servo_hz,
            o->duration_s, o->preroll_s, o->ic_h, o->ic_alpha, o->cam_nonlinear ? "nonlinear" : "linear",
            o->friction ? "coulomb" : "none", o->stops ? "true" : "false", n_xhat, (int)SAFETY_FAULT);
    for (int i = 0; i < SAFETY_TRIP_COUNT; i++) fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_trip_names[i]);
    fprintf(m, "}, \"safety_modes\": {");
    for (int i = 0; i < SAFETY_MODE_COUNT; i++) fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_mode_names[i]);
    fprintf(m, "}}}");
}

/* The record's steps: each column element's copy or conversion, in column order, planned once
 * per file so a record is a few copies and the conversions; a copy that continues the previous
 * one in both the source and the record is merged into it. */
enum { STEP_COPY_ROW, STEP_COPY_TLM, STEP_F4_F8, STEP_I2_I4, STEP_ENUM_U1 };

static void plan_step(sim_runfile_t *rf, uint8_t op, size_t src, size_t dst, size_t len)
{
    if (rf->n_steps > 0) {
        sim_runfile_step_t *p = &rf->steps[rf->n_steps - 1];
        if ((op == STEP_COPY_ROW || op == STEP_COPY_TLM) && p->op == op && p->src + p->len == src &&
            p->dst + p->len == dst) {
            p->len = (uint16_t)(p->len + len);
            return;
        }
    }
    if (rf->n_steps == (int)(sizeof rf->steps / sizeof rf->steps[0]) || dst + len > 1024) /* (a record: <= 1 KiB) */
        host_die("run file: record plan too long");
    rf->steps[rf->n_steps++] = (sim_runfile_step_t){(uint16_t)src, (uint16_t)dst, (uint16_t)len, op};
}

static void plan_record(sim_runfile_t *rf)
{
    size_t len = 0;
    rf->n_steps = 0;
    for (size_t i = 0; i < N_COLUMNS; i++) {
        const col_t *c = &COLUMNS[i];
        for (int k = 0; k < col_count(c, rf->n_xhat); k++) {
            const size_t to = col_type_bytes[c->type];
            if (c->from == FROM_ROW) {
                plan_step(rf, STEP_COPY_ROW, c->offset + to * (size_t)k, len, to);
            } else {
                const size_t src = c->offset + col_from_bytes[c->from] * (size_t)k;
                switch (c->from) {
                case FROM_F4: plan_step(rf, STEP_F4_F8, src, len, to); break;
                case FROM_I2: plan_step(rf, STEP_I2_I4, src, len, to); break;
                case FROM_ENUM: plan_step(rf, STEP_ENUM_U1, src, len, to); break;
                default: plan_step(rf, STEP_COPY_TLM, src, len, col_from_bytes[c->from]); break; /* U2, U4 */
                }
            }
            len += to;
        }
    }
    rf->rec_len = len;
}

void sim_runfile_open(sim_runfile_t *rf, const char *out_dir, const sim_opts_t *o, int n_xhat, const char *gain_name)
{
    memset(rf, 0, offsetof(sim_runfile_t, rec));
    rf->n_xhat = n_xhat;
    plan_record(rf);
    if (mkdir(out_dir, 0755) != 0 && errno != EEXIST) host_die("--out %s: %s", out_dir, strerror(errno));
    snprintf(rf->path, sizeof rf->path, "%s/run.bin", out_dir);
    snprintf(rf->tmp, sizeof rf->tmp, "%s/run.bin.part", out_dir);
    rf->f = fopen(rf->tmp, "wb");
    if (!rf->f) host_die("cannot write %s: %s", rf->tmp, strerror(errno));
    /* One record is ~300 B per tick: the records gather in rf->rec (1 MiB) and go out in one
     * write each (the stream unbuffered, so they are not copied again into its buffer). */
    setvbuf(rf->f, NULL, _IONBF, 0);
    char *hdr = NULL;
    size_t hlen = 0;
    FILE *m = open_memstream(&hdr, &hlen);
    if (!m) host_die("out of memory");
    write_columns(m, n_xhat);
    write_meta(m, o, n_xhat, gain_name);
    fclose(m);
    uint32_t n = (uint32_t)hlen;
    if (fwrite("AERORUN1", 1, 8, rf->f) != 8 || fwrite(&n, 4, 1, rf->f) != 1 || fwrite(hdr, 1, hlen, rf->f) != hlen)
        host_die("write %s: %s", rf->tmp, strerror(errno));
    free(hdr);
}

/* The records gathered in rf->rec to the file. */
static void flush(sim_runfile_t *rf)
{
    if (rf->used && fwrite(rf->rec, 1, rf->used, rf->f) != rf->used) host_die("write %s: %s", rf->tmp, strerror(errno));
    rf->used = 0;
}

/* Each column element converted to the file type: float -> f8, int16 -> i4, an enum (an int)
 * -> u1, the rest as they are. */
void sim_runfile_write(sim_runfile_t *rf, const sim_row_t *row, const app_telemetry_t *tlm)
{
    if (rf->used + rf->rec_len > sizeof rf->rec) flush(rf);
    uint8_t *rec = rf->rec + rf->used;
    const char *r = (const char *)row, *t = (const char *)tlm;
    for (int i = 0; i < rf->n_steps; i++) {
        const sim_runfile_step_t *st = &rf->steps[i];
        uint8_t *dst = rec + st->dst;
        switch (st->op) {
        case STEP_COPY_ROW: memcpy(dst, r + st->src, st->len); break;
        case STEP_COPY_TLM: memcpy(dst, t + st->src, st->len); break;
        case STEP_F4_F8: {
            float f;
            memcpy(&f, t + st->src, sizeof f);
            const double d = f;
            memcpy(dst, &d, sizeof d);
            break;
        }
        case STEP_I2_I4: {
            int16_t i2;
            memcpy(&i2, t + st->src, sizeof i2);
            const int32_t i4 = i2;
            memcpy(dst, &i4, sizeof i4);
            break;
        }
        default: { /* STEP_ENUM_U1 */
            int e;
            memcpy(&e, t + st->src, sizeof e);
            *dst = (uint8_t)e;
            break;
        }
        }
    }
    rf->used += rf->rec_len;
}

const char *sim_runfile_close(sim_runfile_t *rf)
{
    flush(rf);
    if (fclose(rf->f) != 0) host_die("write %s: %s", rf->tmp, strerror(errno));
    rf->f = NULL;
    if (rename(rf->tmp, rf->path) != 0) host_die("rename %s: %s", rf->tmp, strerror(errno));
    return rf->path;
}
