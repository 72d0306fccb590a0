/* main_sim.c: the host-in-the-loop runner: the firmware's host build and hostsim in one process, in lockstep. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "app.h"
#include "board_host.h"
#include "board_rig.h"
#include "board_storage.h"
#include "host_glue.h"
#include "gainfile.h"
#include "plant.h"
#include "sim_metrics.h"

/*
 * One process, one tick loop, exactly the firmware's: board_wait_tick(), encoders from hostsim,
 * app_step(), servo pulse to hostsim, plant_step(). The runner plays the operator: it uploads
 * the gain set, commits it, commands the tunnel airspeed, arms at release and sends the ground
 * station heartbeat, all as the typed, already-authenticated app_cmd_t the link layer would
 * produce (the signed wire path is exercised end to end by the ground-station tests).
 *
 * Initial condition: the firmware zeroes its encoders at power-up, with the wing at rest. The
 * operator then moves the wing by hand to the initial displacement during a "pre-roll" (a smooth
 * half-cosine over 80 % of it, then held), and releases it at t = 0, arming the controller at
 * the same tick. Everything is recorded from the release on (t_s >= 0).
 *
 * Output: <out>/run.bin, the fixed-record file read by aeroctl.runfile (one record per tick).
 *
 * Batch mode (--batch FILE, issue 18): many scenarios in one process, one line of FILE each
 * (the same options, after those on the command line), no run file: each scenario's verdict
 * and figures (sim_metrics.h, the keys of aeroctl.analysis.classify) as one JSON line on
 * stdout, in order. aeroctl.simrun.run_batch() is the Python side.
 */

#define MAX_FAULTS 16
#define MAX_PROFILE 64

static const char *prog = "aeroctl-sim";



typedef struct {
    const char *model, *rig, *gains, *out, *flash, *name;
    int batch;                /* a line of --batch: no --out, no run file, metrics on stdout */
    double duration_s, tick_hz, servo_hz, preroll_s;
    int substeps, open_loop, cam_nonlinear, friction, stops, decimation;
    double ic_h, ic_alpha;
    double prof_t[MAX_PROFILE], prof_u[MAX_PROFILE];
    size_t n_prof;
    int prof_steps;
    double noise[2];
    unsigned long long seed;
    double gs_silent_at_s;
    double save_at_s;         /* --save-at: SAVE_GAINS at this time (INFINITY: never) */
    long long power_loss_bytes; /* --power-loss-after: armed at the save tick (-1: never) */
    int boot_from_flash;      /* --boot-from-flash: no upload; report the gain set app_init loaded */
    int n_glitch, n_dropout, n_gust, n_impulse, n_overrun;
    struct { int ch; double t; int jump; long dur; } glitch[MAX_FAULTS];
    struct { int ch; double t; long dur; } dropout[MAX_FAULTS];
    struct { double t0, dur, peak; } gust[MAX_FAULTS];
    struct { double t0, dur, f, m; } impulse[MAX_FAULTS];
    struct { double t; int missed; } overrun[MAX_FAULTS];
    int n_excite;             /* --excite: EXC_START commands (armed runs only) */
    struct { double t; exc_config_t cfg; } excite[MAX_FAULTS];
    double excite_dur_s[MAX_FAULTS];
} opts_t;


/* Split "a:b:c" into up to n numbers; returns how many. */
static int channel(const char *flag, const char *s, const char **rest)
{
    if (strncmp(s, "h:", 2) == 0 || strncmp(s, "plunge:", 7) == 0) {
        *rest = strchr(s, ':') + 1;
        return PLANT_ENC_PLUNGE;
    }
    if (strncmp(s, "alpha:", 6) == 0 || strncmp(s, "pitch:", 6) == 0) {
        *rest = strchr(s, ':') + 1;
        return PLANT_ENC_PITCH;
    }
    host_die("%s: channel must be h or alpha in '%s'", flag, s);
    return -1;
}

/* --excite KIND:T:DUR:AMP[:A:B]; the firmware validates the config itself (exc_start). */
static void parse_excite(opts_t *o, const char *s)
{
    static const char *const kinds[] = {"step", "chirp", "prbs"};
    static const exc_kind_t codes[] = {EXC_STEP, EXC_CHIRP, EXC_PRBS};
    if (o->n_excite == MAX_FAULTS) host_die("--excite: at most %d", MAX_FAULTS);
    const char *colon = strchr(s, ':');
    int kind = -1;
    for (int i = 0; i < 3 && colon; i++)
        if ((size_t)(colon - s) == strlen(kinds[i]) && !strncmp(s, kinds[i], strlen(kinds[i]))) kind = i;
    if (kind < 0) host_die("--excite: want step|chirp|prbs:T:DUR:AMP[:A:B], got '%s'", s);
    double v[5] = {0, 0, 0, 0, 0};
    int n = host_fields("--excite", colon + 1, v, 5);
    if (n != (codes[kind] == EXC_STEP ? 3 : 5)) host_die("--excite %s: wrong number of fields in '%s'", kinds[kind], s);
    if (!(v[0] >= 0) || !(v[1] > 0 && v[1] <= 86400)) host_die("--excite: want T >= 0 and 0 < DUR <= 86400 in '%s'", s);
    exc_config_t *c = &o->excite[o->n_excite].cfg;
    memset(c, 0, sizeof *c);
    c->kind = codes[kind];
    c->amplitude_rad = (float)v[2];
    o->excite[o->n_excite].t = v[0];
    if (c->kind == EXC_CHIRP) {
        c->f0_hz = (float)v[3];
        c->f1_hz = (float)v[4];
    } else if (c->kind == EXC_PRBS) {
        if (!(v[3] >= 1 && v[3] <= 65535) || !(v[4] >= 1 && v[4] <= 65535))
            host_die("--excite prbs: ticks per bit and seed must be in [1, 65535] in '%s'", s);
        c->prbs_bit_ticks = (uint16_t)v[3];
        c->prbs_seed = (uint16_t)v[4];
    }
    o->excite_dur_s[o->n_excite] = v[1];
    o->n_excite++;
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: %s --model FILE --rig FILE --out DIR [options]\n"
            "Runs the firmware (host build) against the simulated rig in lockstep.\n"
            "  --model FILE        rig model file (the plant reads it)\n"
            "  --rig FILE          the firmware's rig parameters from the same model file\n"
            "                      (python -m aeroctl.rigcodegen MODEL DIR writes rig_config.txt)\n"
            "  --gains FILE        gain set in the runner's binary form (aeroctl writes it); required\n"
            "                      unless --open-loop\n"
            "  --open-loop         never arm: the servo stays at neutral\n"
            "  --duration S        simulated seconds after release (default 10)\n"
            "  --speed U           constant airspeed [m/s]\n"
            "  --profile T:U,...   airspeed breakpoints (linear; --profile-steps for steps)\n"
            "  --ic H,ALPHA        initial plunge [m] and pitch [rad] at release (default 0,0)\n"
            "  --preroll S         time before release: boot, upload, hand displacement (0.5)\n"
            "  --tick-hz F         firmware tick and plant step rate (1000)\n"
            "  --substeps N        RK4 sub-steps per tick (1; 4 reproduces runs before issue 18)\n"
            "  --servo-hz F        PWM frame rate 50..333 (model file)\n"
            "  --cam linear|nonlinear, --friction none|coulomb, --no-stops\n"
            "  --noise NH,NA       encoder noise std dev [counts]; --seed N\n"
            "  --glitch CH:T:JUMP:TICKS, --dropout CH:T:TICKS   (CH = h or alpha, T in s)\n"
            "  --gust T0:DUR:PEAK_MPS, --impulse T0:DUR:FORCE_N:MOMENT_NM\n"
            "  --overrun T:MISSED  make the tick at time T report MISSED overrun ticks\n"
            "  --gs-silent-at T    the ground station stops its heartbeat at time T\n"
            "  --excite KIND:T:DUR:AMP[:A:B]  command EXC_START at time T for DUR s, amplitude AMP [rad]:\n"
            "                      step, chirp (A:B = f0:f1 Hz) or prbs (A:B = ticks per bit:seed);\n"
            "                      the firmware excites only while armed\n"
            "  --flash FILE        gain storage file (default: RAM)\n"
            "  --decimation N      firmware telemetry decimation (1)\n"
            "  --save-at T         command SAVE_GAINS at time T (while disarmed: use with --open-loop);\n"
            "                      prints 'save: ok' on stdout when acked\n"
            "  --power-loss-after BYTES  from the save tick on (from boot without --save-at), cut power\n"
            "                      after BYTES bytes of gain-slot writes (erase = 1): exit status 75\n"
            "  --boot-from-flash   upload nothing; print 'boot: rc=N NAME set=S entries=N hash=H crc32=C'\n"
            "                      for the set app_init loaded from --flash (--gains not needed)\n"
            "  --batch FILE        run every line of FILE ('-': stdin) as one scenario: the line's options\n"
            "                      follow those of the command line (whitespace-separated, no quoting);\n"
            "                      '#' lines and empty lines are skipped. No run file: one JSON line per\n"
            "                      scenario on stdout (verdict, settling time, peaks, trip) in order.\n"
            "                      Not with --out, --flash, --save-at, --power-loss-after, --boot-from-flash\n"
            "  --name TEXT         the scenario's name in its batch JSON line\n",
            prog);
}

static void parse(int argc, char **argv, opts_t *o, int batch)
{
    memset(o, 0, sizeof *o);
    o->batch = batch;
    optind = 0; /* glibc: start a fresh scan (batch mode parses once per line) */
    o->duration_s = 10.0;
    o->tick_hz = 1000.0;
    o->preroll_s = 0.5;
    o->substeps = 1;
    o->friction = 1;
    o->stops = 1;
    o->decimation = 1;
    o->gs_silent_at_s = INFINITY;
    o->seed = 1;
    o->save_at_s = INFINITY;
    o->power_loss_bytes = -1;
    enum { O_MODEL = 256, O_RIG, O_GAINS, O_OUT, O_DUR, O_SPEED, O_PROFILE, O_PSTEPS, O_IC, O_PREROLL,
           O_TICK, O_SUB, O_SERVO, O_CAM, O_FRIC, O_NOSTOP, O_NOISE, O_SEED, O_GLITCH, O_DROP,
           O_GUST, O_IMP, O_OVR, O_SILENT, O_FLASH, O_DEC, O_OPEN, O_HELP,
           O_SAVE, O_PLOSS, O_BOOTFLASH, O_BATCH, O_NAME, O_EXCITE };
    static const struct option lo[] = {
        {"model", 1, 0, O_MODEL}, {"rig", 1, 0, O_RIG}, {"gains", 1, 0, O_GAINS}, {"out", 1, 0, O_OUT},
        {"duration", 1, 0, O_DUR}, {"speed", 1, 0, O_SPEED}, {"profile", 1, 0, O_PROFILE},
        {"profile-steps", 0, 0, O_PSTEPS}, {"ic", 1, 0, O_IC}, {"preroll", 1, 0, O_PREROLL},
        {"tick-hz", 1, 0, O_TICK}, {"substeps", 1, 0, O_SUB}, {"servo-hz", 1, 0, O_SERVO},
        {"cam", 1, 0, O_CAM}, {"friction", 1, 0, O_FRIC}, {"no-stops", 0, 0, O_NOSTOP},
        {"noise", 1, 0, O_NOISE}, {"seed", 1, 0, O_SEED}, {"glitch", 1, 0, O_GLITCH},
        {"dropout", 1, 0, O_DROP}, {"gust", 1, 0, O_GUST}, {"impulse", 1, 0, O_IMP},
        {"overrun", 1, 0, O_OVR}, {"gs-silent-at", 1, 0, O_SILENT}, {"flash", 1, 0, O_FLASH},
        {"decimation", 1, 0, O_DEC}, {"open-loop", 0, 0, O_OPEN}, {"help", 0, 0, O_HELP},
        {"save-at", 1, 0, O_SAVE}, {"power-loss-after", 1, 0, O_PLOSS},
        {"boot-from-flash", 0, 0, O_BOOTFLASH}, {"batch", 1, 0, O_BATCH}, {"name", 1, 0, O_NAME},
        {"excite", 1, 0, O_EXCITE},
        {0, 0, 0, 0}};
    int c;
    double v[4];
    const char *rest;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "", lo, NULL)) != -1) {
        switch (c) {
        case O_MODEL: o->model = optarg; break;
        case O_RIG: o->rig = optarg; break;
        case O_GAINS: o->gains = optarg; break;
        case O_OUT: o->out = optarg; break;
        case O_FLASH: o->flash = optarg; break;
        case O_DUR: o->duration_s = host_num("--duration", optarg); break;
        case O_SPEED:
            o->prof_t[0] = 0.0;
            o->prof_u[0] = host_num("--speed", optarg);
            o->n_prof = 1;
            break;
        case O_PROFILE: {
            char buf[2048];
            if (strlen(optarg) >= sizeof buf) host_die("--profile: too long");
            strcpy(buf, optarg);
            o->n_prof = 0;
            char *save = NULL;
            for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
                if (o->n_prof == MAX_PROFILE) host_die("--profile: at most %d breakpoints", MAX_PROFILE);
                if (host_fields("--profile", tok, v, 2) != 2) host_die("--profile: want T:U pairs, got '%s'", tok);
                o->prof_t[o->n_prof] = v[0];
                o->prof_u[o->n_prof] = v[1];
                o->n_prof++;
            }
            break;
        }
        case O_PSTEPS: o->prof_steps = 1; break;
        case O_IC: host_pair("--ic", optarg, "H,ALPHA (m, rad)", &o->ic_h, &o->ic_alpha); break;
        case O_PREROLL: o->preroll_s = host_num("--preroll", optarg); break;
        case O_TICK: o->tick_hz = host_num("--tick-hz", optarg); break;
        case O_SUB: o->substeps = (int)host_num("--substeps", optarg); break;
        case O_SERVO: o->servo_hz = host_num("--servo-hz", optarg); break;
        case O_CAM:
            if (!strcmp(optarg, "linear")) o->cam_nonlinear = 0;
            else if (!strcmp(optarg, "nonlinear")) o->cam_nonlinear = 1;
            else host_die("--cam: want linear or nonlinear, got '%s'", optarg);
            break;
        case O_FRIC:
            if (!strcmp(optarg, "none")) o->friction = 0;
            else if (!strcmp(optarg, "coulomb")) o->friction = 1;
            else host_die("--friction: want none or coulomb, got '%s'", optarg);
            break;
        case O_NOSTOP: o->stops = 0; break;
        case O_NOISE: host_pair("--noise", optarg, "NH,NA (counts)", &o->noise[0], &o->noise[1]); break;
        case O_SEED: o->seed = (unsigned long long)host_num("--seed", optarg); break;
        case O_GLITCH:
            if (o->n_glitch == MAX_FAULTS) host_die("--glitch: at most %d", MAX_FAULTS);
            o->glitch[o->n_glitch].ch = channel("--glitch", optarg, &rest);
            if (host_fields("--glitch", rest, v, 3) != 3) host_die("--glitch: want CH:T:JUMP:TICKS");
            o->glitch[o->n_glitch].t = v[0];
            o->glitch[o->n_glitch].jump = (int)v[1];
            o->glitch[o->n_glitch].dur = (long)v[2];
            o->n_glitch++;
            break;
        case O_DROP:
            if (o->n_dropout == MAX_FAULTS) host_die("--dropout: at most %d", MAX_FAULTS);
            o->dropout[o->n_dropout].ch = channel("--dropout", optarg, &rest);
            if (host_fields("--dropout", rest, v, 2) != 2) host_die("--dropout: want CH:T:TICKS");
            o->dropout[o->n_dropout].t = v[0];
            o->dropout[o->n_dropout].dur = (long)v[1];
            o->n_dropout++;
            break;
        case O_GUST:
            if (o->n_gust == MAX_FAULTS) host_die("--gust: at most %d", MAX_FAULTS);
            if (host_fields("--gust", optarg, v, 3) != 3) host_die("--gust: want T0:DUR:PEAK_MPS");
            o->gust[o->n_gust].t0 = v[0];
            o->gust[o->n_gust].dur = v[1];
            o->gust[o->n_gust].peak = v[2];
            o->n_gust++;
            break;
        case O_IMP:
            if (o->n_impulse == MAX_FAULTS) host_die("--impulse: at most %d", MAX_FAULTS);
            if (host_fields("--impulse", optarg, v, 4) != 4) host_die("--impulse: want T0:DUR:FORCE_N:MOMENT_NM");
            o->impulse[o->n_impulse].t0 = v[0];
            o->impulse[o->n_impulse].dur = v[1];
            o->impulse[o->n_impulse].f = v[2];
            o->impulse[o->n_impulse].m = v[3];
            o->n_impulse++;
            break;
        case O_OVR:
            if (o->n_overrun == MAX_FAULTS) host_die("--overrun: at most %d", MAX_FAULTS);
            if (host_fields("--overrun", optarg, v, 2) != 2) host_die("--overrun: want T:MISSED");
            o->overrun[o->n_overrun].t = v[0];
            o->overrun[o->n_overrun].missed = (int)v[1];
            o->n_overrun++;
            break;
        case O_EXCITE: parse_excite(o, optarg); break;
        case O_SILENT: o->gs_silent_at_s = host_num("--gs-silent-at", optarg); break;
        case O_DEC: o->decimation = (int)host_num("--decimation", optarg); break;
        case O_OPEN: o->open_loop = 1; break;
        case O_SAVE: o->save_at_s = host_num("--save-at", optarg); break;
        case O_PLOSS: {
            double b = host_num("--power-loss-after", optarg);
            if (b < 0 || b > 1e9 || b != floor(b)) host_die("--power-loss-after: want a byte count >= 0, got '%s'", optarg);
            o->power_loss_bytes = (long long)b;
            break;
        }
        case O_BOOTFLASH: o->boot_from_flash = 1; break;
        case O_BATCH: host_die("--batch: give it once, on the command line"); break;
        case O_NAME: o->name = optarg; break;
        case O_HELP: usage(stdout); exit(0);
        default: host_die("unknown or incomplete option '%s' (see --help)", argv[optind - 1]);
        }
    }
    if (optind < argc) host_die("unexpected argument '%s' (see --help)", argv[optind]);
    if (!o->model) host_die("--model FILE is required");
    if (!o->rig) host_die("--rig FILE is required (python -m aeroctl.rigcodegen MODEL DIR)");
    if (batch) {
        if (o->out || o->flash || isfinite(o->save_at_s) || o->power_loss_bytes >= 0 || o->boot_from_flash)
            host_die("--batch: no --out, --flash, --save-at, --power-loss-after or --boot-from-flash");
    } else if (!o->out) {
        host_die("--out DIR is required");
    }
    if (!o->gains && !o->open_loop && !o->boot_from_flash)
        host_die("--gains FILE is required unless --open-loop or --boot-from-flash");
    if (o->boot_from_flash && o->gains) host_die("--boot-from-flash: no --gains (nothing is uploaded)");
    if (o->boot_from_flash && !o->flash) host_die("--boot-from-flash needs --flash FILE");
    if (!(o->duration_s > 0 && o->duration_s <= 86400)) host_die("--duration must be in (0, 86400] s");
    if (!(o->tick_hz >= 50 && o->tick_hz <= 20000)) host_die("--tick-hz must be in [50, 20000]");
    if (!(o->preroll_s >= 0.2 && o->preroll_s <= 60)) host_die("--preroll must be in [0.2, 60] s");
    if (o->substeps < 1 || o->substeps > 1000) host_die("--substeps must be in [1, 1000]");
    if (o->servo_hz != 0 && !(o->servo_hz >= 50 && o->servo_hz <= 333)) host_die("--servo-hz must be in [50, 333]");
    if (o->decimation < 1 || o->decimation > 65535) host_die("--decimation must be in [1, 65535]");
    if (fabs(o->ic_h) > 0.04) host_die("--ic: |h| must be within the 0.04 m travel");
    if (fabs(o->ic_alpha) > 0.4) host_die("--ic: |alpha| must be below 0.4 rad");
    if (o->n_prof == 0) {
        o->n_prof = 1;
        o->prof_t[0] = 0;
        o->prof_u[0] = 0;
    }
    for (size_t i = 0; i < o->n_prof; i++) {
        if (o->prof_u[i] < 0) host_die("airspeed must be >= 0 m/s, got %g", o->prof_u[i]);
        if (i && o->prof_t[i] <= o->prof_t[i - 1]) host_die("--profile: times must increase");
    }
}

/* ---- run file ---------------------------------------------------------------------------- */

typedef struct {
    FILE *f;
    uint8_t rec[1024];
    size_t len;
} runfile_t;

static void rf_put(runfile_t *r, const void *p, size_t n)
{
    memcpy(r->rec + r->len, p, n);
    r->len += n;
}
static void rf_f8(runfile_t *r, double v) { rf_put(r, &v, 8); }
static void rf_u4(runfile_t *r, uint32_t v) { rf_put(r, &v, 4); }
static void rf_i4(runfile_t *r, int32_t v) { rf_put(r, &v, 4); }
static void rf_u2(runfile_t *r, uint16_t v) { rf_put(r, &v, 2); }
static void rf_u1(runfile_t *r, uint8_t v) { rf_put(r, &v, 1); }

static const char *const XNAMES[PLANT_N_STATES] = {
    "h_m", "alpha_rad", "beta_rad", "h_dot_m_s", "alpha_dot_rad_s", "beta_dot_rad_s",
    "zeta_h1", "zeta_alpha1", "zeta_beta1", "zeta_h2", "zeta_alpha2", "zeta_beta2"};

static void json_str(FILE *f, const char *s)
{
    fputc('"', f);
    for (; s && *s; s++) {
        if (*s == '"' || *s == '\\') fputc('\\', f);
        if ((unsigned char)*s < 0x20) fprintf(f, "\\u%04x", *s);
        else fputc(*s, f);
    }
    fputc('"', f);
}

static void write_header(FILE *f, const opts_t *o, int n_xhat, const char *gain_name)
{
    char *hdr = NULL;
    size_t hlen = 0;
    FILE *m = open_memstream(&hdr, &hlen);
    fprintf(m, "{\"columns\": [[\"t_s\",\"f8\"],[\"tick\",\"u4\"],[\"U_mps\",\"f8\"]");
    for (int i = 0; i < PLANT_N_STATES; i++) fprintf(m, ",[\"%s\",\"f8\"]", XNAMES[i]);
    fprintf(m, ",[\"enc_h_counts\",\"u2\"],[\"enc_alpha_counts\",\"u2\"],[\"y_h_m\",\"f8\"],"
               "[\"y_alpha_rad\",\"f8\"],[\"flap_fb_rad\",\"f8\"],[\"flap_exc_rad\",\"f8\"],"
               "[\"flap_cmd_rad\",\"f8\"],[\"flap_applied_rad\",\"f8\"],[\"pulse_us\",\"f8\"],"
               "[\"servo_latched_rad\",\"f8\"]");
    for (int i = 0; i < n_xhat; i++) fprintf(m, ",[\"xhat_%d\",\"f8\"]", i);
    fprintf(m, ",[\"safety_state\",\"u1\"],[\"trip_reason\",\"u1\"],[\"entry\",\"i4\"],"
               "[\"status_bits\",\"u4\"],[\"cond_mask\",\"u4\"],[\"overruns_total\",\"u4\"],"
               "[\"glitches_total\",\"u4\"],[\"plant_flags\",\"u4\"],[\"stall\",\"u1\"],[\"stop\",\"u1\"]]");
    fprintf(m, ", \"meta\": {\"runner\": \"aeroctl-sim\", \"model\": ");
    json_str(m, o->model);
    fprintf(m, ", \"gains\": ");
    json_str(m, o->gains ? o->gains : "");
    fprintf(m, ", \"gain_set_name\": ");
    json_str(m, gain_name);
    fprintf(m, ", \"open_loop\": %s, \"tick_hz\": %.17g, \"substeps\": %d, \"servo_hz\": %.17g,"
               " \"duration_s\": %.17g, \"preroll_s\": %.17g, \"ic\": [%.17g, %.17g],"
               " \"cam\": \"%s\", \"friction\": \"%s\", \"hard_stops\": %s, \"n_xhat\": %d,"
               " \"fault_state_code\": %d, \"trip_reasons\": {",
            o->open_loop ? "true" : "false", o->tick_hz, o->substeps, o->servo_hz, o->duration_s,
            o->preroll_s, o->ic_h, o->ic_alpha, o->cam_nonlinear ? "nonlinear" : "linear",
            o->friction ? "coulomb" : "none", o->stops ? "true" : "false", n_xhat, (int)SAFETY_FAULT);
    for (int i = 0; i < SAFETY_TRIP_COUNT; i++)
        fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_trip_names[i]);
    fprintf(m, "}, \"safety_modes\": {");
    for (int i = 0; i < SAFETY_MODE_COUNT; i++)
        fprintf(m, "%s\"%d\": \"%s\"", i ? ", " : "", i, safety_mode_names[i]);
    fprintf(m, "}}}");
    fclose(m);
    uint32_t n = (uint32_t)hlen;
    fwrite("AERORUN1", 1, 8, f);
    fwrite(&n, 4, 1, f);
    fwrite(hdr, 1, hlen, f);
    free(hdr);
}

/* ---- plant callbacks for the host board ------------------------------------------------------ */


static double profile_at(const opts_t *o, double t)
{
    if (o->n_prof == 1 || t <= o->prof_t[0]) return o->prof_u[0];
    for (size_t i = 1; i < o->n_prof; i++) {
        if (t < o->prof_t[i]) {
            if (o->prof_steps) return o->prof_u[i - 1];
            double w = (t - o->prof_t[i - 1]) / (o->prof_t[i] - o->prof_t[i - 1]);
            return o->prof_u[i - 1] + w * (o->prof_u[i] - o->prof_u[i - 1]);
        }
    }
    return o->prof_u[o->n_prof - 1];
}

/* One scenario: the run file under o->out, or (batch) its figures into *mt. Returns the exit code. */
static int run(const opts_t *op, sim_metrics_t *mt)
{
    opts_t o = *op;
    static gains_set_t gset;
    char gname[GAINS_NAME_LEN + 1] = "";
    if (o.gains) {
        char err[256];
        if (gainfile_read(o.gains, &gset, err, sizeof err) != 0) host_die("%s", err);
        memcpy(gname, gset.name, GAINS_NAME_LEN);
    }

    plant_config_t pc = plant_config_default();
    pc.tick_hz = o.tick_hz;
    pc.substeps = o.substeps;
    pc.pwm_frame_hz = o.servo_hz;
    pc.nonlinear_cam = o.cam_nonlinear;
    pc.friction = o.friction;
    pc.hard_stops = o.stops;
    pc.encoder_noise_counts[0] = o.noise[0];
    pc.encoder_noise_counts[1] = o.noise[1];
    pc.noise_seed = o.seed;
    plant_t *plant = NULL;
    char perr[512];
    if (plant_create(o.model, &pc, &plant, perr, sizeof perr) != 0) host_die("%s", perr);

    /* Scenario times are relative to the release; the plant's clock starts at boot. */
    const long pre_ticks = lround(o.preroll_s * o.tick_hz);
    const double t_boot = -pre_ticks / o.tick_hz;
    {
        double pt[MAX_PROFILE], pu[MAX_PROFILE];
        for (size_t i = 0; i < o.n_prof; i++) {
            pt[i] = o.prof_t[i] - t_boot;
            pu[i] = o.prof_u[i];
        }
        if (plant_set_airspeed_profile(plant, pt, pu, o.n_prof,
                                       o.prof_steps ? PLANT_PROFILE_STEPS : PLANT_PROFILE_LINEAR))
            host_die("bad airspeed profile");
    }
    for (int i = 0; i < o.n_gust; i++)
        if (plant_add_gust(plant, o.gust[i].t0 - t_boot, o.gust[i].dur, o.gust[i].peak)) host_die("bad --gust");
    for (int i = 0; i < o.n_impulse; i++)
        if (plant_add_impulse(plant, o.impulse[i].t0 - t_boot, o.impulse[i].dur, o.impulse[i].f, o.impulse[i].m))
            host_die("bad --impulse");
    for (int i = 0; i < o.n_glitch; i++) {
        long k = lround(o.glitch[i].t * o.tick_hz) + pre_ticks;
        if (k < 0 || plant_inject_encoder_glitch(plant, o.glitch[i].ch, (uint64_t)k, o.glitch[i].jump,
                                                 (uint64_t)o.glitch[i].dur))
            host_die("bad --glitch");
    }
    for (int i = 0; i < o.n_dropout; i++) {
        long k = lround(o.dropout[i].t * o.tick_hz) + pre_ticks;
        if (k < 0 || plant_inject_encoder_dropout(plant, o.dropout[i].ch, (uint64_t)k, (uint64_t)o.dropout[i].dur))
            host_die("bad --dropout");
    }

    board_host_setup_t setup = {
        .io = host_plant_io(plant),
        .pacing = BOARD_HOST_LOCKSTEP, .link_rx_fd = -1, .link_tx_fd = -1, .flash_path = o.flash};
    board_host_configure(&setup);
    for (int i = 0; i < o.n_overrun; i++) {
        long k = lround(o.overrun[i].t * o.tick_hz) + pre_ticks + 1;
        if (k < 1 || board_host_inject_overrun((uint32_t)k, (uint32_t)o.overrun[i].missed)) host_die("bad --overrun");
    }
    static app_rig_t rig;
    {
        static char text[65536];
        FILE *rf_in = fopen(o.rig, "rb");
        if (!rf_in) host_die("--rig %s: %s", o.rig, strerror(errno));
        size_t n = fread(text, 1, sizeof text - 1, rf_in);
        fclose(rf_in);
        text[n] = 0;
        char err[256];
        if (app_rig_parse(&rig, text, err, sizeof err) != 0) host_die("--rig %s: %s", o.rig, err);
    }
    for (size_t i = 0; i < o.n_prof; i++)
        if (o.prof_u[i] > rig.airspeed_max_m_s)
            host_die("airspeed must be in [0, %g] m/s (the rig's airspeed_max_m_s), got %g", (double)rig.airspeed_max_m_s, o.prof_u[i]);
    board_config_t bc;
    const board_config_t base = BOARD_CONFIG_DEFAULT;
    board_config_from_rig(&bc, &base, &rig, (uint32_t)lround(o.tick_hz), (float)o.servo_hz);
    int rc = board_init(&bc);
    if (rc) host_die("board_init: %s", board_err_name((board_err_t)-rc));

    static app_params_t ap;
    static app_state_t as;
    static app_out_t out;
    static gains_storage_t storage_table;
    storage_table = board_gain_storage();
    const gains_storage_t *storage = &storage_table;
    if (app_params_from_rig(&ap, &rig, (float)o.tick_hz, storage) != 0) host_die("--rig %s: unusable values", o.rig);
    /* batch: no telemetry frames are needed (the figures come from the plant and the servo
     * output), so the firmware assembles one every 65535 ticks only */
    ap.telemetry_decimation = mt ? (uint16_t)65535 : (uint16_t)o.decimation;
    const int boot_rc = app_init(&as, &ap, NULL);
    if (o.boot_from_flash) {
        /* which set the boot loaded: crc32 over the whole active gains_set_t tells sets apart */
        const gains_set_t *act = gains_active(&as.gains);
        char nm[GAINS_NAME_LEN + 1] = "";
        memcpy(nm, act->name, GAINS_NAME_LEN);
        memcpy(gname, act->name, GAINS_NAME_LEN);
        printf("boot: rc=%d %s set=%s entries=%u hash=", boot_rc,
               boot_rc <= 0 && -boot_rc < GAINS_ERR_COUNT ? gains_err_names[-boot_rc] : "?", nm[0] ? nm : "-",
               (unsigned)act->n_entries);
        for (int i = 0; i < GAINS_HASH_LEN; i++) printf("%02x", act->hash[i]);
        printf(" crc32=%08x\n", (unsigned)gains_crc32(0, act, sizeof *act));
        fflush(stdout);
    }
    if (o.power_loss_bytes >= 0 && !isfinite(o.save_at_s)) board_host_power_loss_after(o.power_loss_bytes);

    char path[4096] = "", tmp[4096] = "";
    runfile_t rf = {.f = NULL};
    const int n_xhat = o.gains ? gset.entry[0].n_states
                       : gains_active(&as.gains)->n_entries ? gains_active(&as.gains)->entry[0].n_states
                                                            : PLANT_N_STATES;
    const long total = pre_ticks + lround(o.duration_s * o.tick_hz);
    if (mt) {
        if (sim_metrics_init(mt, 1.0 / o.tick_hz, (size_t)(total - pre_ticks)) != 0) host_die("out of memory");
    } else {
        if (mkdir(o.out, 0755) != 0 && errno != EEXIST) host_die("--out %s: %s", o.out, strerror(errno));
        snprintf(path, sizeof path, "%s/run.bin", o.out);
        snprintf(tmp, sizeof tmp, "%s/run.bin.part", o.out);
        rf.f = fopen(tmp, "wb");
        if (!rf.f) host_die("cannot write %s: %s", tmp, strerror(errno));
        /* One record is ~300 B per tick: a 1 MiB buffer turns 750 write calls per 10 s into 3. */
        static char rf_buf[1 << 20];
        setvbuf(rf.f, rf_buf, _IOFBF, sizeof rf_buf);
        write_header(rf.f, &o, n_xhat, gname);
    }

    const long hb_every = lround(0.1 * o.tick_hz);
    const long hold_ticks = lround(0.8 * pre_ticks);
    int upload_next = 0, committed = 0, armed_sent = 0, save_sent = 0, exc_sent = 0;
    uint32_t seq = 0;
    float cmd_airspeed = -1.0f;
    int exit_code = 0;
    for (long k = 0; k < total; k++) {
        app_cmd_t cmds[APP_MAX_CMDS_PER_TICK];
        static gains_entry_t upl;
        uint16_t nc = 0;
        const double t_rel = (k - pre_ticks) / o.tick_hz;
        /* operator: upload, commit, airspeed, heartbeat, arm at release */
        if (o.gains && upload_next < gset.n_entries) {
            upl = gset.entry[upload_next];
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_UPLOAD_ENTRY;
            c->seq = ++seq;
            c->arg.upload.index = (uint16_t)upload_next;
            c->arg.upload.n_entries = gset.n_entries;
            memcpy(c->arg.upload.set_name, gset.name, GAINS_NAME_LEN);
            memcpy(c->arg.upload.set_hash, gset.hash, GAINS_HASH_LEN);
            c->arg.upload.entry = &upl;
            upload_next++;
        } else if (o.gains && !committed) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_COMMIT_GAINS;
            c->seq = ++seq;
            committed = 1;
        }
        float u_now = (float)profile_at(&o, t_rel);
        if (fabsf(u_now - cmd_airspeed) >= 0.05f && (k % 10) == 0) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_SET_AIRSPEED;
            c->seq = ++seq;
            c->arg.airspeed_m_s = u_now;
            cmd_airspeed = u_now;
        }
        if (k % hb_every == 0 && t_rel < o.gs_silent_at_s) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_HEARTBEAT;
            c->seq = ++seq;
        }
        if (!save_sent && t_rel >= o.save_at_s && nc < APP_MAX_CMDS_PER_TICK) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_SAVE_GAINS;
            c->seq = ++seq;
            save_sent = 1;
            if (o.power_loss_bytes >= 0) board_host_power_loss_after(o.power_loss_bytes);
        }
        if (exc_sent < o.n_excite && k > pre_ticks && t_rel >= o.excite[exc_sent].t && nc < APP_MAX_CMDS_PER_TICK) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_EXC_START;
            c->seq = ++seq;
            c->arg.exc = o.excite[exc_sent].cfg;
            c->arg.exc.duration_ticks = (uint32_t)lround(o.excite_dur_s[exc_sent] * o.tick_hz);
            exc_sent++;
        }
        if (k == pre_ticks && !o.open_loop && !o.boot_from_flash && !armed_sent) {
            app_cmd_t *c = &cmds[nc++];
            memset(c, 0, sizeof *c);
            c->kind = APP_CMD_ARM;
            c->seq = ++seq;
            armed_sent = 1;
        }

        /* the hand: move the wing to the initial condition, hold it, release at k = pre_ticks */
        if (k < pre_ticks) host_hand_preroll(plant, k, hold_ticks, o.tick_hz, o.ic_h, o.ic_alpha);

        app_in_t in = {0};
        uint32_t missed = board_wait_tick();
        in.tick = board_get_tick_count();
        in.missed_ticks = missed;
        board_read_encoder_counts(in.enc_raw_counts);
        in.cmds = cmds;
        in.n_cmds = nc;
        app_step(&as, &ap, &in, &out);
        for (uint16_t i = 0; i < out.n_acks; i++) {
            if (!out.acks[i].ok && out.acks[i].kind != APP_CMD_HEARTBEAT) {
                fprintf(stderr, "%s: t=%.3f s: firmware refused %s: %s (detail %d)\n", prog, t_rel,
                        app_cmd_names[out.acks[i].kind], app_nack_names[out.acks[i].reason],
                        (int)out.acks[i].detail);
                if (out.acks[i].kind == APP_CMD_UPLOAD_ENTRY || out.acks[i].kind == APP_CMD_COMMIT_GAINS ||
                    out.acks[i].kind == APP_CMD_ARM || out.acks[i].kind == APP_CMD_SAVE_GAINS ||
                    out.acks[i].kind == APP_CMD_EXC_START)
                    exit_code = 3;
            }
        }
        for (uint16_t i = 0; i < out.n_acks; i++)
            if (out.acks[i].ok && out.acks[i].kind == APP_CMD_SAVE_GAINS) {
                printf("save: ok\n");
                fflush(stdout);
            }
        uint32_t pulse_ns = (out.pulse_us > 0 && out.pulse_us < 4.0e6f) ? (uint32_t)(out.pulse_us * 1000.0f + 0.5f) : 0;
        (void)board_write_servo_pulse_ns(pulse_ns);
        if (plant_step(plant) != 0) host_die("plant_step failed");

        if (mt && k >= pre_ticks) {
            double x[PLANT_N_STATES];
            plant_get_state(plant, x);
            const uint32_t fl = plant_get_flags(plant);
            if (sim_metrics_add(mt, t_rel, x[0], x[1], out.beta_rad, as.safety.mode == SAFETY_FAULT,
                                (int)as.safety.trip, (fl & PLANT_FLAG_STALL) != 0,
                                (fl & (PLANT_FLAG_STOP_PLUNGE | PLANT_FLAG_STOP_PITCH)) != 0))
                host_die("out of memory");
        } else if (k >= pre_ticks && out.telemetry_ready) {
            const app_telemetry_t *t = &out.tlm;
            double x[PLANT_N_STATES];
            plant_get_state(plant, x);
            uint32_t fl = plant_get_flags(plant);
            uint16_t enc[2];
            plant_read_encoders(plant, enc);
            rf.len = 0;
            rf_f8(&rf, t_rel);
            rf_u4(&rf, t->tick);
            rf_f8(&rf, plant_airspeed_mps(plant));
            for (int i = 0; i < PLANT_N_STATES; i++) rf_f8(&rf, x[i]);
            rf_u2(&rf, t->raw_counts[0]);
            rf_u2(&rf, t->raw_counts[1]);
            rf_f8(&rf, t->y[0]);
            rf_f8(&rf, t->y[1]);
            rf_f8(&rf, t->u_fb_rad);
            rf_f8(&rf, t->exc_rad);
            rf_f8(&rf, t->beta_cmd_rad);
            rf_f8(&rf, t->beta_applied_rad);
            rf_f8(&rf, t->pulse_us);
            rf_f8(&rf, plant_servo_command_rad(plant));
            for (int i = 0; i < n_xhat; i++) rf_f8(&rf, i < t->n_states ? t->xhat[i] : 0.0);
            rf_u1(&rf, (uint8_t)t->mode);
            rf_u1(&rf, (uint8_t)t->trip);
            rf_i4(&rf, t->entry);
            rf_u4(&rf, t->status_bits);
            rf_u4(&rf, t->cond_mask);
            rf_u4(&rf, t->overruns_total);
            rf_u4(&rf, t->glitches_total);
            rf_u4(&rf, fl);
            rf_u1(&rf, (fl & PLANT_FLAG_STALL) ? 1 : 0);
            rf_u1(&rf, (fl & (PLANT_FLAG_STOP_PLUNGE | PLANT_FLAG_STOP_PITCH)) ? 1 : 0);
            if (fwrite(rf.rec, 1, rf.len, rf.f) != rf.len) host_die("write %s: %s", tmp, strerror(errno));
        }
    }
    plant_destroy(plant);
    if (rf.f) {
        if (fclose(rf.f) != 0) host_die("write %s: %s", tmp, strerror(errno));
        if (rename(tmp, path) != 0) host_die("rename %s: %s", tmp, strerror(errno));
        printf("%s\n", path);
    }
    return exit_code;
}

/* ---- batch mode -------------------------------------------------------------------------- */

#define BATCH_MAX_ARGS 512

/* argv of one batch line: the command line's options (without --batch FILE), then the line's
 * whitespace-separated words (written into `line`). Returns argc. */
static int batch_argv(int argc, char **argv, char *line, char **out)
{
    int n = 0;
    out[n++] = argv[0];
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--batch")) { i++; continue; }
        if (!strncmp(argv[i], "--batch=", 8)) continue;
        if (n == BATCH_MAX_ARGS - 1) host_die("too many options");
        out[n++] = argv[i];
    }
    for (char *save = NULL, *w = strtok_r(line, " \t\r\n", &save); w; w = strtok_r(NULL, " \t\r\n", &save)) {
        if (n == BATCH_MAX_ARGS - 1) host_die("too many options");
        out[n++] = w;
    }
    out[n] = NULL;
    return n;
}

static int batch_main(int argc, char **argv, const char *file)
{
    FILE *in = strcmp(file, "-") ? fopen(file, "r") : stdin;
    if (!in) host_die("--batch %s: %s", file, strerror(errno));
    /* Read every line first and check each one's options, so a bad line 50 stops the batch
     * before line 1 runs; then run them in order. */
    size_t n_lines = 0, cap = 0;
    char **lines = NULL, *buf = NULL;
    size_t blen = 0;
    ssize_t got;
    int *line_no = NULL, no = 0;
    while ((got = getline(&buf, &blen, in)) >= 0) {
        no++;
        const char *p = buf + strspn(buf, " \t\r\n");
        if (!*p || *p == '#') continue;
        if (n_lines == cap) {
            cap = cap ? 2 * cap : 64;
            char **nl = realloc(lines, cap * sizeof *nl);
            int *nn = realloc(line_no, cap * sizeof *nn);
            if (!nl || !nn) host_die("out of memory");
            lines = nl;
            line_no = nn;
        }
        lines[n_lines] = strdup(buf);
        if (!lines[n_lines]) host_die("out of memory");
        line_no[n_lines++] = no;
    }
    free(buf);
    if (in != stdin) fclose(in);
    if (n_lines == 0) host_die("--batch %s: no scenario lines", file);
    static char *av[BATCH_MAX_ARGS];
    char label[128];
    opts_t o;
    for (size_t i = 0; i < n_lines; i++) {
        char *copy = strdup(lines[i]);
        if (!copy) host_die("out of memory");
        snprintf(label, sizeof label, "%s: --batch %s line %d", prog, file, line_no[i]);
        host_set_prog(label);
        parse(batch_argv(argc, argv, copy, av), av, &o, 1);
        free(copy);
    }
    int worst = 0;
    sim_metrics_t mt;
    const char *trip_names[SAFETY_TRIP_COUNT];
    for (int i = 0; i < SAFETY_TRIP_COUNT; i++) trip_names[i] = safety_trip_names[i];
    for (size_t i = 0; i < n_lines; i++) {
        snprintf(label, sizeof label, "%s: --batch %s line %d", prog, file, line_no[i]);
        host_set_prog(label);
        parse(batch_argv(argc, argv, lines[i], av), av, &o, 1);
        int rc = run(&o, &mt);
        if (rc > worst) worst = rc;
        printf("{\"line\": %d, \"name\": ", line_no[i]);
        json_str(stdout, o.name ? o.name : "");
        printf(", \"exit_code\": %d, ", rc);
        sim_metrics_print_json(stdout, &mt, trip_names, SAFETY_TRIP_COUNT);
        printf("}\n");
        fflush(stdout);
        sim_metrics_free(&mt);
        free(lines[i]);
    }
    free(lines);
    free(line_no);
    return worst;
}

int main(int argc, char **argv)
{
    host_set_prog(prog);
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--help")) break;
        if (!strcmp(argv[i], "--batch")) {
            if (i + 1 >= argc) host_die("--batch needs a FILE (or '-')");
            return batch_main(argc, argv, argv[i + 1]);
        }
    }
    opts_t o;
    parse(argc, argv, &o, 0);
    return run(&o, NULL);
}
