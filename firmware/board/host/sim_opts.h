/* sim_opts.h: the host runner's command line (aeroctl-sim --help) as a checked sim_opts_t. */
#ifndef AEROCTL_SIM_OPTS_H
#define AEROCTL_SIM_OPTS_H

#include <stddef.h>

#include "exc.h"
#include "host_glue.h"

#define SIM_MAX_FAULTS  16
#define SIM_MAX_PROFILE 64

typedef struct {
    const char *model, *rig, *gains, *out, *flash, *name;
    int batch; /* a line of --batch: no --out, no run file, metrics on stdout */
    double duration_s, tick_hz, servo_hz, preroll_s;
    int substeps, rk4_stages, open_loop, cam_nonlinear, friction, stops, decimation;
    double ic_h, ic_alpha;
    double prof_t[SIM_MAX_PROFILE], prof_u[SIM_MAX_PROFILE];
    size_t n_prof;
    int prof_steps;
    double noise[2];
    unsigned long long seed;
    double gs_silent_at_s;
    double save_at_s;           /* --save-at: SAVE_GAINS at this time (INFINITY: never) */
    long long power_loss_bytes; /* --power-loss-after: armed at the save tick (-1: never) */
    int boot_from_flash;        /* --boot-from-flash: no upload; report the gain set app_init loaded */
    double arm_at_s;            /* --arm-at: plain ARM at this time (NAN: arm on release, or at 0 without an --ic) */
    int n_push;
    host_push_t push[16];
    int n_glitch, n_dropout, n_gust, n_impulse, n_overrun;
    struct {
        int ch;
        double t;
        int jump;
        long dur;
    } glitch[SIM_MAX_FAULTS];
    struct {
        int ch;
        double t;
        long dur;
    } dropout[SIM_MAX_FAULTS];
    struct {
        double t0, dur, peak;
    } gust[SIM_MAX_FAULTS];
    struct {
        double t0, dur, f, m;
    } impulse[SIM_MAX_FAULTS];
    struct {
        double t;
        int missed;
    } overrun[SIM_MAX_FAULTS];
    int n_excite; /* --excite: EXC_START commands (armed runs only) */
    struct {
        double t;
        exc_config_t cfg;
    } excite[SIM_MAX_FAULTS];
    double excite_dur_s[SIM_MAX_FAULTS];
} sim_opts_t;

/* Parses and checks argv (host_die with one line naming the option on bad input; --help
 * prints the usage and exits 0). `batch`: a line of --batch (no --out, no run file).
 * Airspeeds above the rig's cap are refused by main, which reads the rig parameters. */
void sim_opts_parse(int argc, char **argv, sim_opts_t *o, int batch);
/* The commanded tunnel airspeed at t_rel seconds after the release (the --speed/--profile). */
double sim_opts_airspeed_at(const sim_opts_t *o, double t_rel);

#endif
