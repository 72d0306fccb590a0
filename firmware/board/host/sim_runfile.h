/* sim_runfile.h: the runner's run file (<out>/run.bin, read by aeroctl.runfile): one column
 * table gives both the header's column list and every record's bytes. */
#ifndef AEROCTL_SIM_RUNFILE_H
#define AEROCTL_SIM_RUNFILE_H

#include <stdint.h>
#include <stdio.h>

#include "app.h"
#include "gains.h"
#include "plant.h"
#include "sim_opts.h"

/* One record: a tick after the release, the true plant state (this struct) and the firmware's
 * telemetry of the same tick (app_telemetry_t). The column table in sim_runfile.c names every
 * column once, with its file type and where it comes from. */
typedef struct {
    double t_s; /* since the release */
    double U_mps;
    double x[PLANT_N_STATES]; /* the plant's true state, h_m .. zeta_beta2 */
    double servo_latched_rad;
    double xhat[GAINS_MAX_STATES]; /* the telemetry's x^, 0 past its n_states; the first
                                          * n_xhat are written */
    uint32_t plant_flags;
    uint8_t stall, stop;
} sim_row_t;

/* One step of a record (sim_runfile_open() plans them from the column table): copy len bytes
 * of the row or the telemetry at src to the record at dst, or convert one value. */
typedef struct {
    uint16_t src, dst, len;
    uint8_t op;
} sim_runfile_step_t;

typedef struct {
    FILE *f;
    char path[4096], tmp[4096]; /* run.bin, written as run.bin.part and renamed on close */
    int n_xhat;
    size_t rec_len, used;
    int n_steps;
    sim_runfile_step_t steps[64 + GAINS_MAX_STATES]; /* (adjacent copies merged) */
    uint8_t rec[1 << 20]; /* records not yet written: one write per MiB (~3,400 records); last,
                           * so sim_runfile_open() clears only what is before it */
} sim_runfile_t;

/* Creates <out_dir>/run.bin.part and writes the header: magic "AERORUN1", u32 length, JSON
 * {"columns": [[name, type], ...], "meta": {...}}. host_die on an I/O error. */
void sim_runfile_open(sim_runfile_t *rf, const char *out_dir, const sim_opts_t *o, int n_xhat, const char *gain_name);
/* Appends one record (the columns in table order, little-endian, no padding). */
void sim_runfile_write(sim_runfile_t *rf, const sim_row_t *row, const app_telemetry_t *tlm);
/* The header's column list for n_xhat observer states: the JSON array [[name, type], ...]
 * (aeroctl-sim --columns N prints it, so other writers of run files take it from here). */
void sim_runfile_columns(FILE *f, int n_xhat);
/* s as a JSON string literal (quotes and escapes), for the header and batch lines. */
void sim_json_str(FILE *f, const char *s);
/* Flushes, closes and renames the file to run.bin; returns its path. */
const char *sim_runfile_close(sim_runfile_t *rf);

#endif
