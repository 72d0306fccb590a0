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
#include "board_tick.h"
#include "board_storage.h"
#include "host_glue.h"
#include "gainfile.h"
#include "plant.h"
#include "sim_metrics.h"
#include "sim_operator.h"
#include "sim_opts.h"
#include "sim_runfile.h"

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
 * Parts: sim_opts (the command line), sim_operator (the operator script), sim_runfile (the run
 * file, one column table), sim_metrics (batch figures), gainfile (the gain-set file); the tick
 * is every board's (firmware/board/board_tick.h), the hand's pre-roll is hostsim's.
 *
 * Batch mode (--batch FILE): many scenarios in one process, one line of FILE each
 * (the same options, after those on the command line), no run file: each scenario's verdict
 * and figures (sim_metrics.h, the keys of aeroctl.analysis.classify) as one JSON line on
 * stdout, in order. aeroctl.simrun.run_batch() is the Python side.
 */


static const char *prog = "aeroctl-sim";


/* One scenario: the run file under o->out, or (batch) its figures into *mt. Returns the exit code. */
/* The time [s] since the release at tick k, formed where it is used (a division, which the
 * pre-roll's ticks and a run file's ticks without telemetry do not need). */
static inline double since_release(long k, long pre_ticks, double tick_hz) { return (k - pre_ticks) / tick_hz; }

static int run(const sim_opts_t *op, sim_metrics_t *mt)
{
    sim_opts_t o = *op;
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
    pc.rk4_stages = o.rk4_stages;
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
        double pt[SIM_MAX_PROFILE], pu[SIM_MAX_PROFILE];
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
    for (int i = 0; i < o.n_push; i++)
        if (plant_add_hand(plant, o.push[i].at_s - t_boot, o.push[i].ramp_s, o.push[i].for_s, o.push[i].h_m,
                           o.push[i].alpha_rad))
            host_die("bad --push");
    for (int i = 0; i < o.n_glitch; i++) {
        long k = lround(o.glitch[i].t * o.tick_hz) + pre_ticks;
        if (k < 0 ||
            plant_inject_encoder_glitch(plant, o.glitch[i].ch, (uint64_t)k, o.glitch[i].jump,
                                        (uint64_t)o.glitch[i].dur))
            host_die("bad --glitch");
    }
    for (int i = 0; i < o.n_dropout; i++) {
        long k = lround(o.dropout[i].t * o.tick_hz) + pre_ticks;
        if (k < 0 || plant_inject_encoder_dropout(plant, o.dropout[i].ch, (uint64_t)k, (uint64_t)o.dropout[i].dur))
            host_die("bad --dropout");
    }

    board_host_setup_t setup = {
        .plant = plant, .pacing = BOARD_HOST_LOCKSTEP, .link_rx_fd = -1, .link_tx_fd = -1, .flash_path = o.flash};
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
            host_die("airspeed must be in [0, %g] m/s (the rig's airspeed_max_m_s), got %g",
                     (double)rig.airspeed_max_m_s, o.prof_u[i]);
    board_config_t bc;
    const board_config_t base = BOARD_CONFIG_DEFAULT;
    board_config_from_rig(&bc, &base, &rig, (uint32_t)lround(o.tick_hz), (float)o.servo_hz);
    int rc = board_init(&bc);
    if (rc) host_die("board_init: %s", board_err_name((board_err_t)-rc));

    static app_params_t ap;
    static app_state_t as;
    static gains_storage_t storage_table;
    storage_table = board_gain_storage();
    const gains_storage_t *storage = &storage_table;
    if (app_params_from_rig(&ap, &rig, (float)o.tick_hz, storage) != 0) host_die("--rig %s: unusable values", o.rig);
    /* batch: no telemetry frames are needed (the figures come from the plant and the servo
     * output), so the firmware assembles one every 65535 ticks only */
    ap.telemetry_decimation = mt ? (uint16_t)65535 : (uint16_t)o.decimation;
    const int boot_rc = app_init(&as, &ap, NULL);
    /* The runner's firmware has no link peer: the operator script hands its commands to the
     * tick loop directly (board_tick.h); the rest of the tick is every board's. */
    static board_loop_t loop;
    (void)board_loop_init(&loop, &as, &ap, NULL, NULL, NULL);
    const app_out_t *out = &loop.out;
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

    static sim_runfile_t rf;
    const int n_xhat = o.gains               ? gset.entry[0].n_states
        : gains_active(&as.gains)->n_entries ? gains_active(&as.gains)->entry[0].n_states
                                             : PLANT_N_STATES;
    const long total = pre_ticks + lround(o.duration_s * o.tick_hz);
    if (mt) {
        if (sim_metrics_init(mt, 1.0 / o.tick_hz, (size_t)(total - pre_ticks), PLANT_FLAG_STALL,
                             PLANT_FLAG_STOP_PLUNGE | PLANT_FLAG_STOP_PITCH) != 0)
            host_die("out of memory");
    } else {
        sim_runfile_open(&rf, o.out, &o, n_xhat, gname);
    }

    static sim_operator_t oper;
    sim_operator_init(&oper, &o, o.gains ? &gset : NULL, pre_ticks);
    int exit_code = 0;
    for (long k = 0; k < total; k++) {
        app_cmd_t cmds[APP_MAX_CMDS_PER_TICK];
        const uint16_t nc = sim_operator_tick(&oper, k, cmds);
        for (uint16_t i = 0; i < nc; i++) /* the operator arms the set it finds active */
            if (cmds[i].kind == APP_CMD_ARM || cmds[i].kind == APP_CMD_ARM_ON_RELEASE)
                memcpy(cmds[i].arg.arm_hash, gains_active(&loop.app->gains)->hash, GAINS_HASH_LEN);
        /* the hand: move the wing to the initial condition, hold it, release at k = pre_ticks */
        if (k <= pre_ticks) (void)plant_hand_preroll(plant, k, pre_ticks, o.tick_hz, o.ic_h, o.ic_alpha);

        board_tick_in_t in;
        board_tick_sample(&in);
        in.cmds = cmds;
        in.n_cmds = nc;
        int end_code;
        (void)board_loop_tick(&loop, &in, &end_code); /* no link: no OP_TEST_END */
        if (out->n_acks && sim_operator_read_acks(out, since_release(k, pre_ticks, o.tick_hz))) exit_code = 3;
        /* records pair the plant state of tick k (what the encoders read) with the firmware's
         * telemetry of tick k, so t_s is exact for both; the flags are the step's */
        double x[PLANT_N_STATES];
        if (mt) /* the batch figures read h and alpha alone */
            plant_get_state_head(plant, x, 2);
        else
            plant_get_state(plant, x);
        if (plant_step(plant) != 0) host_die("plant_step failed");

        if (mt && k >= pre_ticks) {
            if (sim_metrics_add(mt, since_release(k, pre_ticks, o.tick_hz), x[0], x[1], out->beta_rad,
                                as.safety.mode == SAFETY_FAULT, (int)as.safety.trip, plant_get_flags(plant)))
                host_die("out of memory");
        } else if (k >= pre_ticks && out->telemetry_ready) {
            const app_telemetry_t *t = &out->tlm;
            static sim_row_t row;
            row.t_s = since_release(k, pre_ticks, o.tick_hz);
            row.U_mps = plant_airspeed_mps(plant);
            memcpy(row.x, x, sizeof row.x);
            row.servo_latched_rad = plant_servo_command_rad(plant);
            for (int i = 0; i < n_xhat; i++) row.xhat[i] = i < t->n_states ? t->xhat[i] : 0.0;
            row.plant_flags = plant_get_flags(plant);
            row.stall = (row.plant_flags & PLANT_FLAG_STALL) ? 1 : 0;
            row.stop = (row.plant_flags & (PLANT_FLAG_STOP_PLUNGE | PLANT_FLAG_STOP_PITCH)) ? 1 : 0;
            sim_runfile_write(&rf, &row, t);
        }
    }
    plant_destroy(plant);
    if (!mt) printf("%s\n", sim_runfile_close(&rf));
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
        if (!strcmp(argv[i], "--batch")) {
            i++;
            continue;
        }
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
    sim_opts_t o;
    for (size_t i = 0; i < n_lines; i++) {
        char *copy = strdup(lines[i]);
        if (!copy) host_die("out of memory");
        snprintf(label, sizeof label, "%s: --batch %s line %d", prog, file, line_no[i]);
        host_set_prog(label);
        sim_opts_parse(batch_argv(argc, argv, copy, av), av, &o, 1);
        free(copy);
    }
    int worst = 0;
    sim_metrics_t mt;
    const char *trip_names[SAFETY_TRIP_COUNT];
    for (int i = 0; i < SAFETY_TRIP_COUNT; i++) trip_names[i] = safety_trip_names[i];
    for (size_t i = 0; i < n_lines; i++) {
        snprintf(label, sizeof label, "%s: --batch %s line %d", prog, file, line_no[i]);
        host_set_prog(label);
        sim_opts_parse(batch_argv(argc, argv, lines[i], av), av, &o, 1);
        int rc = run(&o, &mt);
        if (rc > worst) worst = rc;
        printf("{\"line\": %d, \"name\": ", line_no[i]);
        sim_json_str(stdout, o.name ? o.name : "");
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
        if (!strcmp(argv[i], "--columns")) {
            /* --columns N: the run file's column list for N observer states, then exit */
            double n = i + 1 < argc ? host_num("--columns", argv[i + 1]) : -1;
            if (argc != 3 || !(n >= 1 && n <= GAINS_MAX_STATES && n == floor(n)))
                host_die("--columns N: alone, with N the observer states (1..%d)", GAINS_MAX_STATES);
            sim_runfile_columns(stdout, (int)n);
            putchar('\n');
            return 0;
        }
        if (!strcmp(argv[i], "--batch")) {
            if (i + 1 >= argc) host_die("--batch needs a FILE (or '-')");
            return batch_main(argc, argv, argv[i + 1]);
        }
    }
    sim_opts_t o;
    sim_opts_parse(argc, argv, &o, 0);
    return run(&o, NULL);
}
