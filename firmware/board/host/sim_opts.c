/* sim_opts.c: the host runner's option parsing and checks (sim_opts.h). */
#define _POSIX_C_SOURCE 200809L
#include "sim_opts.h"

#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host_glue.h"
#include "plant.h"

static const char *prog = "aeroctl-sim";

/* Split "a:b:c" into up to n numbers; returns how many. */
/* One more fault for a list holding *n: refuses a full list and another count of fields than
 * `want` (`form`: what the option takes); the fields land in v. Returns the new fault's index. */
static int fault_fields(const char *opt, int *n, const char *arg, double *v, int want, const char *form)
{
    if (*n == SIM_MAX_FAULTS) host_die("%s: at most %d", opt, SIM_MAX_FAULTS);
    if (host_fields(opt, arg, v, want) != want) host_die("%s: want %s", opt, form);
    return (*n)++;
}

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
static void parse_excite(sim_opts_t *o, const char *s)
{
    static const char *const kinds[] = {"step", "chirp", "prbs"};
    static const exc_kind_t codes[] = {EXC_STEP, EXC_CHIRP, EXC_PRBS};
    if (o->n_excite == SIM_MAX_FAULTS) host_die("--excite: at most %d", SIM_MAX_FAULTS);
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
            "  --model FILE        rig model file (the plant reads it), or its runner form\n"
            "                      (aeroctl.simrun.write_runner_model: no TOML parse)\n"
            "  --rig FILE          the firmware's rig parameters from the same model file\n"
            "                      (python -m aeroctl.rigcodegen MODEL DIR writes rig_config.txt)\n"
            "  --gains FILE        gain-set file (gains/sets/NAME.toml, as aeroctl design writes it),\n"
            "                      or its runner form (aeroctl.simrun.write_runner_gains: no TOML\n"
            "                      parse, the same set hash); required unless --open-loop\n"
            "  --open-loop         never arm: the servo stays at neutral\n"
            "  --duration S        simulated seconds after release (default 10)\n"
            "  --speed U           constant airspeed [m/s]\n"
            "  --profile T:U,...   airspeed breakpoints (linear; --profile-steps for steps)\n"
            "  --ic H,ALPHA        initial plunge [m] and pitch [rad] at release (default 0,0)\n"
            "  --preroll S         time before release: boot, upload, hand displacement (1.5)\n"
            "  --tick-hz F         firmware tick and plant step rate (1000)\n"
            "  --substeps N        RK4 sub-steps per tick (1; 4 with --rk4-stages reproduces the older runs)\n"
            "  --rk4-stages        every sub-step through the plant's four right-hand-side stages, not\n"
            "                      the same RK4 step as cached transition matrices (rounding apart)\n"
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
            "  --push h=M,alpha=RAD,at=S,for=S[,ramp=S]  a hand pulls the wing to (h, alpha) from time S\n"
            "                      over ramp (0.3 s), holds it `for` s, lets go (a force, not a clamp)\n"
            "  --arm-at T          a plain ARM at time T (T <= 0: while the wing is held); default: with an\n"
            "                      --ic, ARM_ON_RELEASE in the pre-roll (armed at the release), else ARM at 0\n"
            "  --boot-from-flash   upload nothing; print 'boot: rc=N NAME set=S entries=N hash=H crc32=C'\n"
            "                      for the set app_init loaded from --flash (--gains not needed)\n"
            "  --batch FILE        run every line of FILE ('-': stdin) as one scenario: the line's options\n"
            "                      follow those of the command line (whitespace-separated, no quoting);\n"
            "                      '#' lines and empty lines are skipped. No run file: one JSON line per\n"
            "                      scenario on stdout (verdict, settling time, peaks, trip) in order.\n"
            "                      Not with --out, --flash, --save-at, --power-loss-after, --boot-from-flash\n"
            "  --name TEXT         the scenario's name in its batch JSON line\n"
            "  --columns N         print the run file's column list for N observer states (JSON) and exit\n",
            prog);
}
void sim_opts_parse(int argc, char **argv, sim_opts_t *o, int batch)
{
    memset(o, 0, sizeof *o);
    o->batch = batch;
    optind = 0; /* glibc: start a fresh scan (batch mode parses once per line) */
    o->duration_s = 10.0;
    o->tick_hz = 1000.0;
    o->preroll_s = 1.5; /* the last 20 %, 0.3 s, is the hold an arm on release needs (0.2 s) */
    o->arm_at_s = NAN;
    o->substeps = 1;
    o->friction = 1;
    o->stops = 1;
    o->decimation = 1;
    o->gs_silent_at_s = INFINITY;
    o->seed = 1;
    o->save_at_s = INFINITY;
    o->power_loss_bytes = -1;
    enum {
        O_MODEL = 256,
        O_RIG,
        O_GAINS,
        O_OUT,
        O_DUR,
        O_SPEED,
        O_PROFILE,
        O_PSTEPS,
        O_IC,
        O_PREROLL,
        O_TICK,
        O_SUB,
        O_SERVO,
        O_CAM,
        O_FRIC,
        O_NOSTOP,
        O_NOISE,
        O_SEED,
        O_GLITCH,
        O_DROP,
        O_GUST,
        O_IMP,
        O_OVR,
        O_SILENT,
        O_FLASH,
        O_DEC,
        O_OPEN,
        O_HELP,
        O_SAVE,
        O_PLOSS,
        O_BOOTFLASH,
        O_BATCH,
        O_NAME,
        O_EXCITE,
        O_PUSH,
        O_ARMAT,
        O_RK4
    };
    static const struct option lo[] = {{"model", 1, 0, O_MODEL},
                                       {"rig", 1, 0, O_RIG},
                                       {"gains", 1, 0, O_GAINS},
                                       {"out", 1, 0, O_OUT},
                                       {"duration", 1, 0, O_DUR},
                                       {"speed", 1, 0, O_SPEED},
                                       {"profile", 1, 0, O_PROFILE},
                                       {"profile-steps", 0, 0, O_PSTEPS},
                                       {"ic", 1, 0, O_IC},
                                       {"preroll", 1, 0, O_PREROLL},
                                       {"tick-hz", 1, 0, O_TICK},
                                       {"substeps", 1, 0, O_SUB},
                                       {"rk4-stages", 0, 0, O_RK4},
                                       {"servo-hz", 1, 0, O_SERVO},
                                       {"cam", 1, 0, O_CAM},
                                       {"friction", 1, 0, O_FRIC},
                                       {"no-stops", 0, 0, O_NOSTOP},
                                       {"noise", 1, 0, O_NOISE},
                                       {"seed", 1, 0, O_SEED},
                                       {"glitch", 1, 0, O_GLITCH},
                                       {"dropout", 1, 0, O_DROP},
                                       {"gust", 1, 0, O_GUST},
                                       {"impulse", 1, 0, O_IMP},
                                       {"overrun", 1, 0, O_OVR},
                                       {"gs-silent-at", 1, 0, O_SILENT},
                                       {"flash", 1, 0, O_FLASH},
                                       {"decimation", 1, 0, O_DEC},
                                       {"open-loop", 0, 0, O_OPEN},
                                       {"help", 0, 0, O_HELP},
                                       {"save-at", 1, 0, O_SAVE},
                                       {"power-loss-after", 1, 0, O_PLOSS},
                                       {"boot-from-flash", 0, 0, O_BOOTFLASH},
                                       {"batch", 1, 0, O_BATCH},
                                       {"name", 1, 0, O_NAME},
                                       {"push", 1, 0, O_PUSH},
                                       {"arm-at", 1, 0, O_ARMAT},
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
                if (o->n_prof == SIM_MAX_PROFILE) host_die("--profile: at most %d breakpoints", SIM_MAX_PROFILE);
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
        case O_RK4: o->rk4_stages = 1; break;
        case O_SERVO: o->servo_hz = host_num("--servo-hz", optarg); break;
        case O_CAM:
            if (!strcmp(optarg, "linear"))
                o->cam_nonlinear = 0;
            else if (!strcmp(optarg, "nonlinear"))
                o->cam_nonlinear = 1;
            else
                host_die("--cam: want linear or nonlinear, got '%s'", optarg);
            break;
        case O_FRIC:
            if (!strcmp(optarg, "none"))
                o->friction = 0;
            else if (!strcmp(optarg, "coulomb"))
                o->friction = 1;
            else
                host_die("--friction: want none or coulomb, got '%s'", optarg);
            break;
        case O_NOSTOP: o->stops = 0; break;
        case O_NOISE: host_pair("--noise", optarg, "NH,NA (counts)", &o->noise[0], &o->noise[1]); break;
        case O_SEED: o->seed = (unsigned long long)host_num("--seed", optarg); break;
        case O_GLITCH: {
            const int ch = channel("--glitch", optarg, &rest);
            const int i = fault_fields("--glitch", &o->n_glitch, rest, v, 3, "CH:T:JUMP:TICKS");
            o->glitch[i].ch = ch, o->glitch[i].t = v[0], o->glitch[i].jump = (int)v[1], o->glitch[i].dur = (long)v[2];
            break;
        }
        case O_DROP: {
            const int ch = channel("--dropout", optarg, &rest);
            const int i = fault_fields("--dropout", &o->n_dropout, rest, v, 2, "CH:T:TICKS");
            o->dropout[i].ch = ch, o->dropout[i].t = v[0], o->dropout[i].dur = (long)v[1];
            break;
        }
        case O_GUST: {
            const int i = fault_fields("--gust", &o->n_gust, optarg, v, 3, "T0:DUR:PEAK_MPS");
            o->gust[i].t0 = v[0], o->gust[i].dur = v[1], o->gust[i].peak = v[2];
            break;
        }
        case O_IMP: {
            const int i = fault_fields("--impulse", &o->n_impulse, optarg, v, 4, "T0:DUR:FORCE_N:MOMENT_NM");
            o->impulse[i].t0 = v[0], o->impulse[i].dur = v[1], o->impulse[i].f = v[2], o->impulse[i].m = v[3];
            break;
        }
        case O_OVR: {
            const int i = fault_fields("--overrun", &o->n_overrun, optarg, v, 2, "T:MISSED");
            o->overrun[i].t = v[0], o->overrun[i].missed = (int)v[1];
            break;
        }
        case O_EXCITE: parse_excite(o, optarg); break;
        case O_SILENT: o->gs_silent_at_s = host_num("--gs-silent-at", optarg); break;
        case O_DEC: o->decimation = (int)host_num("--decimation", optarg); break;
        case O_OPEN: o->open_loop = 1; break;
        case O_SAVE: o->save_at_s = host_num("--save-at", optarg); break;
        case O_PLOSS: {
            double b = host_num("--power-loss-after", optarg);
            if (b < 0 || b > 1e9 || b != floor(b))
                host_die("--power-loss-after: want a byte count >= 0, got '%s'", optarg);
            o->power_loss_bytes = (long long)b;
            break;
        }
        case O_BOOTFLASH: o->boot_from_flash = 1; break;
        case O_PUSH:
            if (o->n_push == 16) host_die("--push: at most 16");
            host_push_parse("--push", optarg, &o->push[o->n_push++]);
            break;
        case O_ARMAT: o->arm_at_s = host_num("--arm-at", optarg); break;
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


double sim_opts_airspeed_at(const sim_opts_t *o, double t)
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
