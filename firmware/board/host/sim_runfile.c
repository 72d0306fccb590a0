/* sim_runfile.c: the runner's run-file writer; the column table is the one definition of the
 * file's columns (sim_runfile.h). */
#define _POSIX_C_SOURCE 200809L
#include "sim_runfile.h"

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
    "h_m", "alpha_rad", "beta_rad", "h_dot_m_s", "alpha_dot_rad_s", "beta_dot_rad_s",
    "zeta_h1", "zeta_alpha1", "zeta_beta1", "zeta_h2", "zeta_alpha2", "zeta_beta2"};
static const char *const ENC_NAMES[PLANT_ENC_COUNT] = {"enc_h_counts", "enc_alpha_counts"};
static const char *const Y_NAMES[2] = {"y_h_m", "y_alpha_rad"};

/* A column, or a run of `count` columns over an array field (names from `names`, or
 * "<name><i>" when names is NULL; count 0 = the run's n_xhat). */
typedef struct {
    const char *name;
    col_type_t type;
    size_t offset;
    int count;
    const char *const *names;
} col_t;

#define COL(field, type) {#field, type, offsetof(sim_row_t, field), 1, NULL}
static const col_t COLUMNS[] = {
    COL(t_s, COL_F8),
    COL(tick, COL_U4),
    COL(U_mps, COL_F8),
    {"x", COL_F8, offsetof(sim_row_t, x), PLANT_N_STATES, XNAMES},
    {"enc", COL_U2, offsetof(sim_row_t, enc_counts), PLANT_ENC_COUNT, ENC_NAMES},
    {"y", COL_F8, offsetof(sim_row_t, y), 2, Y_NAMES},
    COL(flap_fb_rad, COL_F8),
    COL(flap_exc_rad, COL_F8),
    COL(flap_cmd_rad, COL_F8),
    COL(flap_applied_rad, COL_F8),
    COL(pulse_us, COL_F8),
    COL(servo_latched_rad, COL_F8),
    {"xhat_", COL_F8, offsetof(sim_row_t, xhat), 0, NULL},
    COL(safety_state, COL_U1),
    COL(trip_reason, COL_U1),
    COL(entry, COL_I4),
    COL(status_bits, COL_U4),
    COL(cond_mask, COL_U4),
    COL(overruns_total, COL_U4),
    COL(glitches_total, COL_U4),
    COL(plant_flags, COL_U4),
    COL(stall, COL_U1),
    COL(stop, COL_U1),
};
#undef COL
#define N_COLUMNS (sizeof COLUMNS / sizeof COLUMNS[0])

static int col_count(const col_t *c, int n_xhat) { return c->count ? c->count : n_xhat; }

void sim_json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; s && *s; s++) {
        if (*s == '"' || *s == '\\') fputc('\\', f);
        if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
        else fputc(*s, f);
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
            if (c->count == 1) fprintf(m, "%s[\"%s\",\"%s\"]", sep, c->name, col_type_names[c->type]);
            else if (c->names) fprintf(m, "%s[\"%s\",\"%s\"]", sep, c->names[k], col_type_names[c->type]);
            else fprintf(m, "%s[\"%s%d\",\"%s\"]", sep, c->name, k, col_type_names[c->type]);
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
    fprintf(m, ", \"open_loop\": %s, \"tick_hz\": %.17g, \"substeps\": %d, \"rk4_stages\": %s, \"servo_hz\": %.17g,"
               " \"duration_s\": %.17g, \"preroll_s\": %.17g, \"ic\": [%.17g, %.17g],"
               " \"cam\": \"%s\", \"friction\": \"%s\", \"hard_stops\": %s, \"n_xhat\": %d,"
               " \"fault_state_code\": %d, \"trip_reasons\": {",
            o->open_loop ? "true" : "false", o->tick_hz, o->substeps, o->rk4_stages ? "true" : "false", o->servo_hz, o->duration_s,
            o->preroll_s, o->ic_h, o->ic_alpha, o->cam_nonlinear ? "nonlinear" : "linear",
            o->friction ? "coulomb" : "none", o->stops ? "true" : "false", n_xhat, (int)SAFETY_FAULT);
    for (int i = 0; i < SAFETY_TRIP_COUNT; i++)
        fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_trip_names[i]);
    fprintf(m, "}, \"safety_modes\": {");
    for (int i = 0; i < SAFETY_MODE_COUNT; i++)
        fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_mode_names[i]);
    fprintf(m, "}}}");
}

void sim_runfile_open(sim_runfile_t *rf, const char *out_dir, const sim_opts_t *o, int n_xhat,
                      const char *gain_name)
{
    memset(rf, 0, sizeof *rf);
    rf->n_xhat = n_xhat;
    if (mkdir(out_dir, 0755) != 0 && errno != EEXIST) host_die("--out %s: %s", out_dir, strerror(errno));
    snprintf(rf->path, sizeof rf->path, "%s/run.bin", out_dir);
    snprintf(rf->tmp, sizeof rf->tmp, "%s/run.bin.part", out_dir);
    rf->f = fopen(rf->tmp, "wb");
    if (!rf->f) host_die("cannot write %s: %s", rf->tmp, strerror(errno));
    /* One record is ~300 B per tick: a 1 MiB buffer turns 750 write calls per 10 s into 3. */
    static char buf[1 << 20];
    setvbuf(rf->f, buf, _IOFBF, sizeof buf);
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

void sim_runfile_write(sim_runfile_t *rf, const sim_row_t *row)
{
    size_t len = 0;
    for (size_t i = 0; i < N_COLUMNS; i++) {
        const col_t *c = &COLUMNS[i];
        const size_t b = col_type_bytes[c->type];
        const int n = col_count(c, rf->n_xhat);
        memcpy(rf->rec + len, (const char *)row + c->offset, b * (size_t)n);
        len += b * (size_t)n;
    }
    if (fwrite(rf->rec, 1, len, rf->f) != len) host_die("write %s: %s", rf->tmp, strerror(errno));
}

const char *sim_runfile_close(sim_runfile_t *rf)
{
    if (fclose(rf->f) != 0) host_die("write %s: %s", rf->tmp, strerror(errno));
    rf->f = NULL;
    if (rename(rf->tmp, rf->path) != 0) host_die("rename %s: %s", rf->tmp, strerror(errno));
    return rf->path;
}
