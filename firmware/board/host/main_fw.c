/* main_fw.c: the firmware's host build: core + link on a pty (or stdio) + host board + hostsim plant, lockstep or real time. */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include "app.h"
#include "board_host.h"
#include "board_rig.h"
#include "board_tick.h"
#include "board_storage.h"
#include "host_glue.h"
#include "link.h"
#include "plant.h"
#include "replay_store.h"

/*
 * The tick loop is the one of every board (board.h call order) with the link glue of link.h:
 * bytes from the pty -> link_rx -> app_cmd_t -> app_step -> link_tx -> bytes to the pty.
 * The ground station (aeroctl bridge) talks to the path printed on the first stdout line.
 * Exit: --duration elapsed, a signed OP_TEST_END (exit status = its code), or SIGTERM/SIGINT
 * (servo to neutral, exit 0).
 * Replay floor: with --flash the link's last accepted counter is persisted in the file's replay
 * region (firmware/core/replay_store.h, every 5 s of signed counter) and loaded before the
 * first frame is decoded, so a frame recorded before a restart is refused after it.
 */


static const char *prog = "aeroctl-fw";
enum { MAX_GUSTS = 16, MAX_PUSHES = 16 };
/* --flow-control: how long one link write waits for the reader before the core drops frames. */
enum { FLOW_CONTROL_MS = 2000 };
static volatile sig_atomic_t stop_requested;

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}


static char *slurp(const char *what, const char *path, size_t max)
{
    FILE *f = fopen(path, "rb");
    if (!f) host_die("%s %s: %s", what, path, strerror(errno));
    char *buf = calloc(1, max + 1);
    if (!buf) host_die("out of memory");
    size_t n = fread(buf, 1, max + 1, f);
    fclose(f);
    if (n > max) host_die("%s %s: larger than %zu bytes", what, path, max);
    return buf;
}

/* Key file: 64 hex digits, blank and '#' lines ignored (aeroctl.link.auth format). */
static void read_key(const char *path, uint8_t key[PROTO_KEY_BYTES])
{
    char *text = slurp("--key-file", path, 4096);
    char hex[2 * PROTO_KEY_BYTES + 1];
    size_t n = 0;
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
        while (*line == ' ' || *line == '\t') line++;
        if (*line == '#' || !*line) continue;
        for (char *c = line; *c; c++) {
            if (*c == ' ' || *c == '\t' || *c == '\r') continue;
            if (n == sizeof hex - 1 || !strchr("0123456789abcdefABCDEF", *c))
                host_die("--key-file %s: need %u hex digits", path, 2 * PROTO_KEY_BYTES);
            hex[n++] = *c;
        }
    }
    if (n != 2 * PROTO_KEY_BYTES) host_die("--key-file %s: need %u hex digits, got %zu", path, 2 * PROTO_KEY_BYTES, n);
    /* a key others can read is a leaked key: refuse it, as the tools do */
    struct stat st;
    if (stat(path, &st) == 0 && (st.st_mode & 077))
        host_die("--key-file %s is readable or writable by others (mode %04o): run chmod 600 %s", path,
                 (unsigned)(st.st_mode & 0777), path);
    for (unsigned i = 0; i < PROTO_KEY_BYTES; i++) {
        char b[3] = {hex[2 * i], hex[2 * i + 1], 0};
        key[i] = (uint8_t)strtoul(b, NULL, 16);
    }
    free(text);
}


static void close_truth(FILE *f, const char *path)
{
    if (f && fclose(f) != 0) host_die("--truth %s: %s", path, strerror(errno));
}


/* Real-time pacing diagnostics of the PC (never firmware overruns: board_host.c). */
static void report_host_timing(int realtime)
{
    if (realtime)
        fprintf(stderr,
                "%s: host timing: %u late wake-ups, %u steps over a period of CPU time (not firmware overruns); "
                "link flow control: %u waits for the reader, %u gave up\n",
                prog, (unsigned)board_host_late_wakeups(), (unsigned)board_host_slow_steps(),
                (unsigned)board_host_flow_waits(), (unsigned)board_host_flow_timeouts());
}


/* Boot and exit lines of the replay store (stderr): the floor of the tools' sender (0), the
 * bridge's (1) and this boot's id. */
static void report_replay(const char *when, const replay_store_state_t *rs)
{
    fprintf(stderr,
            "%s: replay store %s: floor %llu, %u valid / %u skipped records at boot, %u writes, %u erases, "
            "%u deferrals, %u errors (last %d); bridge floor %llu, boot %u\n",
            prog, when, (unsigned long long)rs->floors[0], (unsigned)rs->valid_records, (unsigned)rs->skipped_records,
            (unsigned)rs->writes, (unsigned)rs->erases, (unsigned)rs->deferrals, (unsigned)rs->errors, rs->last_error,
            (unsigned long long)rs->floors[1], (unsigned)rs->boot_id);
}

static void usage(FILE *f)
{
    fprintf(f,
            "usage: %s --model FILE --rig FILE --key-file FILE [options]\n"
            "The firmware (host build) against the simulated rig, link on a pseudo-terminal.\n"
            "  --model FILE      rig model file (plant)\n"
            "  --rig FILE        firmware rig parameters (python -m aeroctl.rigcodegen MODEL DIR)\n"
            "  --key-file FILE   per-rig HMAC key (64 hex digits)\n"
            "  --stdio           link on stdin/stdout instead of a pty (no path line)\n"
            "  --realtime        pace ticks to the wall clock (default: lockstep, as fast as possible)\n"
            "  --flow-control    wait (up to %d ms a write) for the link's reader instead of dropping\n"
            "                    frames when it falls behind, as RTS/CTS would; the tick waits with it\n"
            "  --flash FILE      gain slots and replay-floor storage file (default: RAM, lost at exit)\n"
            "  --tick-hz F       control tick (1000)\n"
            "  --speed U         tunnel airspeed [m/s] (0)\n"
            "  --ic H,ALPHA      hand displacement [m, rad], released at --release-at\n"
            "  --release-at T    release time [s] (1)\n"
            "  --cam linear|nonlinear, --servo-hz F (50..333)\n"
            "  --duration S      stop after S simulated seconds (default: until SIGTERM)\n"
            "  --noise NH,NA     encoder noise std dev [counts] (0,0); --seed N (1)\n"
            "  --gust T0:DUR:PEAK_MPS  a 1-cosine gust from T0 s (firmware time) for DUR s, up to %d\n"
            "  --push h=M,alpha=RAD,at=S,for=S[,ramp=S]  a hand pulls the wing to (h, alpha) from\n"
            "                    firmware time S over ramp (0.3 s), holds it for `for` s, lets go (a force,\n"
            "                    not a clamp; alpha_deg=DEG also works); repeatable\n"
            "  --impulse T0:DUR:FORCE_N:MOMENT_NM  a rectangular force/moment pulse (firmware time)\n"
            "  --truth FILE      write the true plant h, alpha (CSV) with every telemetry frame's tick\n",
            prog, FLOW_CONTROL_MS, MAX_GUSTS);
}

int main(int argc, char **argv)
{
    host_set_prog(prog);
    const char *model = NULL, *rig_path = NULL, *key_path = NULL, *flash = NULL, *truth_path = NULL;
    double noise[2] = {0, 0}, seed = 1, gust[MAX_GUSTS][3], impulse[MAX_PUSHES][4];
    int n_gust = 0, n_push = 0, n_impulse = 0;
    host_push_t push[MAX_PUSHES];
    int use_stdio = 0, realtime = 0, cam = 0, flow_control = 0;
    double tick_hz = 1000, speed = 0, ic_h = 0, ic_a = 0, release_at = 1.0, servo_hz = 0, duration = 0;
    enum {
        O_MODEL = 256,
        O_RIG,
        O_KEY,
        O_STDIO,
        O_RT,
        O_FLASH,
        O_TICK,
        O_SPEED,
        O_IC,
        O_REL,
        O_CAM,
        O_SERVO,
        O_DUR,
        O_NOISE,
        O_SEED,
        O_GUST,
        O_TRUTH,
        O_FLOW,
        O_HELP,
        O_PUSH,
        O_IMPULSE
    };
    static const struct option lo[] = {{"model", 1, 0, O_MODEL},     {"rig", 1, 0, O_RIG},
                                       {"key-file", 1, 0, O_KEY},    {"stdio", 0, 0, O_STDIO},
                                       {"realtime", 0, 0, O_RT},     {"flash", 1, 0, O_FLASH},
                                       {"tick-hz", 1, 0, O_TICK},    {"speed", 1, 0, O_SPEED},
                                       {"ic", 1, 0, O_IC},           {"release-at", 1, 0, O_REL},
                                       {"cam", 1, 0, O_CAM},         {"servo-hz", 1, 0, O_SERVO},
                                       {"duration", 1, 0, O_DUR},    {"noise", 1, 0, O_NOISE},
                                       {"seed", 1, 0, O_SEED},       {"gust", 1, 0, O_GUST},
                                       {"truth", 1, 0, O_TRUTH},     {"flow-control", 0, 0, O_FLOW},
                                       {"help", 0, 0, O_HELP},       {"push", 1, 0, O_PUSH},
                                       {"impulse", 1, 0, O_IMPULSE}, {0, 0, 0, 0}};
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "", lo, NULL)) != -1) {
        switch (c) {
        case O_MODEL: model = optarg; break;
        case O_RIG: rig_path = optarg; break;
        case O_KEY: key_path = optarg; break;
        case O_STDIO: use_stdio = 1; break;
        case O_RT: realtime = 1; break;
        case O_FLASH: flash = optarg; break;
        case O_TICK: tick_hz = host_num("--tick-hz", optarg); break;
        case O_SPEED: speed = host_num("--speed", optarg); break;
        case O_IC: host_pair("--ic", optarg, "H,ALPHA (m, rad)", &ic_h, &ic_a); break;
        case O_REL: release_at = host_num("--release-at", optarg); break;
        case O_CAM:
            if (!strcmp(optarg, "linear"))
                cam = 0;
            else if (!strcmp(optarg, "nonlinear"))
                cam = 1;
            else
                host_die("--cam: want linear or nonlinear, got '%s'", optarg);
            break;
        case O_SERVO: servo_hz = host_num("--servo-hz", optarg); break;
        case O_DUR: duration = host_num("--duration", optarg); break;
        case O_NOISE:
            host_pair("--noise", optarg, "NH,NA (counts)", &noise[0], &noise[1]);
            if (!(noise[0] >= 0 && noise[0] <= 100 && noise[1] >= 0 && noise[1] <= 100))
                host_die("--noise: each in [0, 100] counts");
            break;
        case O_SEED:
            seed = host_num("--seed", optarg);
            if (!(seed >= 0 && seed <= 4294967295.0) || seed != floor(seed))
                host_die("--seed: want an integer in [0, 2^32)");
            break;
        case O_GUST:
            if (n_gust == MAX_GUSTS) host_die("--gust: at most %d", MAX_GUSTS);
            if (host_fields("--gust", optarg, gust[n_gust], 3) != 3)
                host_die("--gust: want T0:DUR:PEAK_MPS, got '%s'", optarg);
            if (!(gust[n_gust][0] >= 0 && gust[n_gust][1] > 0 && fabs(gust[n_gust][2]) <= 20))
                host_die("--gust: want T0 >= 0 s, DUR > 0 s, |PEAK| <= 20 m/s, got '%s'", optarg);
            n_gust++;
            break;
        case O_TRUTH: truth_path = optarg; break;
        case O_FLOW: flow_control = 1; break;
        case O_PUSH:
            if (n_push == MAX_PUSHES) host_die("--push: at most %d", MAX_PUSHES);
            host_push_parse("--push", optarg, &push[n_push++]);
            break;
        case O_IMPULSE:
            if (n_impulse == MAX_PUSHES) host_die("--impulse: at most %d", MAX_PUSHES);
            if (host_fields("--impulse", optarg, impulse[n_impulse], 4) != 4)
                host_die("--impulse: want T0:DUR:FORCE_N:MOMENT_NM, got '%s'", optarg);
            if (!(impulse[n_impulse][0] >= 0 && impulse[n_impulse][1] > 0))
                host_die("--impulse: want T0 >= 0 s and DUR > 0 s, got '%s'", optarg);
            n_impulse++;
            break;
        case O_HELP: usage(stdout); return 0;
        default: host_die("unknown or incomplete option '%s' (see --help)", argv[optind - 1]);
        }
    }
    if (optind < argc) host_die("unexpected argument '%s' (see --help)", argv[optind]);
    if (!model) host_die("--model FILE is required");
    if (!rig_path) host_die("--rig FILE is required (make one: python -m aeroctl.rigcodegen MODEL DIR)");
    if (!key_path) host_die("--key-file FILE is required");
    if (!(tick_hz >= 50 && tick_hz <= 20000)) host_die("--tick-hz must be in [50, 20000]");
    if (!(release_at >= 0.2 && release_at <= 3600)) host_die("--release-at must be in [0.2, 3600] s");
    if (servo_hz != 0 && !(servo_hz >= 50 && servo_hz <= 333)) host_die("--servo-hz must be in [50, 333]");
    if (!(duration >= 0 && duration <= 86400)) host_die("--duration must be in [0, 86400] s (0: until killed)");
    if (fabs(ic_h) > 0.04 || fabs(ic_a) > 0.4) host_die("--ic: |h| <= 0.04 m and |alpha| <= 0.4 rad");

    static app_rig_t rig;
    char err[256];
    char *rig_text = slurp("--rig", rig_path, 65536);
    if (app_rig_parse(&rig, rig_text, err, sizeof err) != 0) host_die("--rig %s: %s", rig_path, err);
    free(rig_text);
    if (!(speed >= 0 && speed <= rig.airspeed_max_m_s))
        host_die("--speed must be in [0, %g] m/s (the rig's airspeed_max_m_s)", (double)rig.airspeed_max_m_s);
    static link_params_t lp;
    memset(&lp, 0, sizeof lp);
    lp.proto.rx_direction = PROTO_DIR_UP;
    uint8_t key[PROTO_KEY_BYTES];
    read_key(key_path, key);
    proto_params_set_key(&lp.proto, key); /* the HMAC key blocks precomputed, as on the target */
    memset(key, 0, sizeof key);
    lp.tick_hz = (float)tick_hz;
    lp.status_period_ticks = (uint32_t)lround(0.5 * tick_hz);
    lp.emulator_ops = true; /* the host build is an emulator: OP_TEST_END ends it (disarmed) */
    memcpy(lp.fw_version, "aeroctl-fw host", 15);
    memcpy(lp.rig_model_hash, rig.model_sha256, sizeof lp.rig_model_hash);

    plant_config_t pc = plant_config_default();
    pc.tick_hz = tick_hz;
    pc.pwm_frame_hz = servo_hz;
    pc.nonlinear_cam = cam;
    pc.encoder_noise_counts[0] = noise[0];
    pc.encoder_noise_counts[1] = noise[1];
    pc.noise_seed = (uint64_t)seed;
    plant_t *plant = NULL;
    char perr[512];
    if (plant_create(model, &pc, &plant, perr, sizeof perr) != 0) host_die("%s", perr);
    double t0 = 0, u0 = speed;
    if (plant_set_airspeed_profile(plant, &t0, &u0, 1, PLANT_PROFILE_STEPS)) host_die("bad --speed");
    for (int i = 0; i < n_gust; i++)
        if (plant_add_gust(plant, gust[i][0], gust[i][1], gust[i][2])) host_die("--gust: refused by the plant");
    for (int i = 0; i < n_push; i++)
        if (plant_add_hand(plant, push[i].at_s, push[i].ramp_s, push[i].for_s, push[i].h_m, push[i].alpha_rad))
            host_die("--push: refused by the plant");
    for (int i = 0; i < n_impulse; i++)
        if (plant_add_impulse(plant, impulse[i][0], impulse[i][1], impulse[i][2], impulse[i][3]))
            host_die("--impulse: refused by the plant");
    /* The truth file: one line per telemetry frame, the plant state after the tick's step (the
     * state the frame's x^[k+1|k] estimates), flushed every second so a killed run keeps it. */
    FILE *truth = NULL;
    if (truth_path) {
        truth = fopen(truth_path, "w");
        if (!truth) host_die("--truth %s: %s", truth_path, strerror(errno));
        fprintf(truth, "tick,t_s,h_m,alpha_rad,airspeed_mps\n");
    }

    /* Handlers first: whoever reads the "link:" line may signal at once. */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    int rx_fd = 0, tx_fd = 1, slave_fd = -1;
    if (!use_stdio) {
        int m = posix_openpt(O_RDWR | O_NOCTTY);
        if (m < 0 || grantpt(m) || unlockpt(m)) host_die("cannot open a pseudo-terminal: %s", strerror(errno));
        const char *name = ptsname(m);
        if (!name) host_die("ptsname: %s", strerror(errno));
        /* keep the slave open in raw mode: 8-bit clean for whoever opens it, and the master
         * does not see EIO between clients */
        slave_fd = open(name, O_RDWR | O_NOCTTY);
        struct termios tio;
        if (slave_fd < 0 || tcgetattr(slave_fd, &tio)) host_die("pty %s: %s", name, strerror(errno));
        cfmakeraw(&tio);
        if (tcsetattr(slave_fd, TCSANOW, &tio)) host_die("pty %s: %s", name, strerror(errno));
        rx_fd = tx_fd = m;
        printf("link: %s\n", name);
        fflush(stdout);
    }

    board_host_setup_t setup = {.plant = plant,
                                .pacing = realtime ? BOARD_HOST_REALTIME : BOARD_HOST_LOCKSTEP,
                                .link_rx_fd = rx_fd,
                                .link_tx_fd = tx_fd,
                                .flash_path = flash,
                                .link_flow_control_ms = flow_control ? FLOW_CONTROL_MS : 0};
    board_host_configure(&setup);
    board_config_t bc;
    const board_config_t base = BOARD_CONFIG_DEFAULT;
    board_config_from_rig(&bc, &base, &rig, (uint32_t)lround(tick_hz), (float)servo_hz);
    int rc = board_init(&bc);
    if (rc) host_die("board_init: %s", board_err_name((board_err_t)-rc));

    static app_params_t ap;
    static app_state_t as;
    static link_state_t ls;
    static gains_storage_t storage;
    storage = board_gain_storage();
    if (app_params_from_rig(&ap, &rig, (float)tick_hz, &storage) != 0) host_die("--rig %s: unusable values", rig_path);
    (void)app_init(&as, &ap, NULL);
    /* The stored replay floor becomes the link's last accepted counter before any frame. */
    static board_loop_t loop;
    const replay_storage_t rio = board_replay_storage();
    (void)board_loop_init(&loop, &as, &ap, &ls, &lp, &rio); /* an error is counted and reported, never fatal */
    const replay_store_state_t *rs = &loop.replay;
    const app_out_t *out = &loop.out;
    report_replay("boot", rs);

    const long rel_ticks = lround(release_at * tick_hz);
    const long total = duration > 0 ? lround(duration * tick_hz) : -1;
    for (long k = 0; (total < 0 || k < total) && !stop_requested; k++) {
        (void)plant_hand_preroll(plant, k, rel_ticks, tick_hz, ic_h, ic_a); /* hold, then release */
        board_tick_in_t in;
        board_tick_sample(&in);
        int code;
        if (board_loop_tick(&loop, &in, &code)) {
            /* let the ack out before leaving: the outbox drained and, on a pty, the client has
             * read everything (a hang-up would flush it). The kernel moves pty bytes to the
             * reader's queue asynchronously, so the queue must stay empty for 300 ms; 3 s max. */
            int quiet_ms = 0;
            for (int i = 0; i < 3000 && quiet_ms < 300; i++) {
                const uint8_t *tx;
                size_t pending = link_tx_peek(&ls, &tx);
                if (pending) (void)board_loop_drain(&loop);
                int queued = 0;
                if (slave_fd >= 0 && ioctl(slave_fd, FIONREAD, &queued) != 0) queued = 0;
                quiet_ms = (!pending && queued == 0) ? quiet_ms + 1 : 0;
                if (slave_fd < 0 && !pending) break;
                usleep(1000);
            }
            close_truth(truth, truth_path);
            plant_destroy(plant);
            report_host_timing(realtime);
            report_replay("exit", rs);
            board_exit(code);
        }
        if (plant_step(plant) != 0) host_die("plant_step failed");
        if (truth && out->telemetry_ready) {
            double x[PLANT_N_STATES];
            plant_get_state(plant, x);
            if (fprintf(truth, "%lu,%.6f,%.9e,%.9e,%.6f\n", (unsigned long)out->tlm.tick, plant_time_s(plant), x[0],
                        x[1], plant_airspeed_mps(plant)) < 0)
                host_die("--truth %s: %s", truth_path, strerror(errno));
            if (k % (long)tick_hz == 0 && fflush(truth) != 0) host_die("--truth %s: %s", truth_path, strerror(errno));
        }
    }
    close_truth(truth, truth_path);
    plant_destroy(plant);
    report_host_timing(realtime);
    report_replay("exit", rs);
    board_exit(BOARD_EXIT_OK);
}
