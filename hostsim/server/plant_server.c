/* plant_server.c: the rig plant in its own process, in lockstep with a firmware over a serial link (HIL sensor frames out, HIL actuator frames back). */
#include <errno.h>
#include <math.h>
#include <fcntl.h>
#include <inttypes.h>
#include <poll.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "plant.h"
#include "proto_frame.h"

/*
 * First the firmware announces itself with hil_actuator_t{tick = -1} (a UART drops bytes until
 * the firmware has enabled it, so nothing is sent before); --connect-timeout-ms bounds the wait.
 * Then each tick k = 0, 1, ...:
 *   1. send hil_sensor_t{tick = k, encoder counts sampled at the end of plant step k-1}
 *   2. read frames until a hil_actuator_t arrives (other downlink frames, e.g. telemetry and
 *      acks when the ground-station traffic shares the link, are counted and skipped);
 *      none in time (below)                  -> "missing or late reply", exit 3
 *      its tick is not k                     -> "tick mismatch", exit 4
 *   3. write its pulse into the plant, advance the plant one tick.
 * Timeouts are host time: they only bound a dead or stuck peer, never the result (the firmware
 * under QEMU -icount waits for each sensor frame, so runs are deterministic). The reply clock
 * (--reply-timeout-ms) runs from the moment the firmware has taken the last byte of the tick
 * (the link's send queue, TIOCOUTQ, is empty), and before that from its last progress through
 * them: QEMU's USART takes one byte per main-loop turn and a wakeup of the emulated CPU, so on a
 * loaded host a tick that carries a gain entry (about 1.7 KB) took over 10 s just to be
 * delivered, and a clock started at the write declared a live firmware dead. Where the kernel
 * does not report the queue, the clock runs from the write.
 * Exit codes: 0 done, 1 usage, 2 model/plant/link setup, 3 missing reply, 4 tick mismatch,
 * 5 link closed or I/O error. Errors are one line on stderr.
 * Log (--log FILE): CSV, one row per tick: tick,t_s,h_m,alpha_rad,beta_rad,pulse_us,enc_plunge,
 * enc_pitch, then h_dot_m_s,alpha_dot_rad_s,beta_dot_rad_s, the six aero lag states zeta_*,
 * U_mps, servo_latched_rad, plant_flags: the plant after the step and the pulse that drove it
 * (%.17g: doubles round-trip exactly).
 *
 * Operator traffic (HIL on one link, multiplexed by channel; main.c of the STM32 board):
 *   --inject FILE    records {u32 tick, u32 len, len bytes} (little-endian, ticks ascending):
 *                    the bytes (already framed and signed by the ground-station side) go out
 *                    just before the sensor frame of that tick, so a command lands on an exact
 *                    tick and runs are repeatable.
 *   --downlink FILE  every byte received from the firmware, raw (telemetry, acks, HIL replies).
 * The hand (the host runner's pre-roll, firmware/board/host/main_sim.c): with --ic H,ALPHA and
 * --preroll-ticks P the wing is moved from rest to (H, ALPHA) along a half cosine over the first
 * 80 % of P ticks, held, and released at tick P; the plant starts at rest.
 */

enum { EXIT_OK = 0, EXIT_USAGE, EXIT_SETUP, EXIT_MISSING, EXIT_MISMATCH, EXIT_IO };

typedef struct {
    const char *model;
    const char *connect; /* UNIX socket path */
    const char *device;  /* tty / pty path */
    const char *log;
    double airspeed_m_s;
    double plunge0_m;
    double pitch0_rad;
    long ticks;
    long reply_timeout_ms;
    long connect_timeout_ms;
    int ideal_servo;
    const char *inject;
    const char *downlink;
    double ic_h_m, ic_alpha_rad;
    long preroll_ticks;
    double tick_hz, servo_hz;
    long substeps;
    int cam_nonlinear, no_friction, no_stops;
} server_opts_t;

static int fail(int code, const char *fmt, const char *a, const char *b)
{
    fprintf(stderr, "plant_server: ");
    fprintf(stderr, fmt, a, b);
    fputc('\n', stderr);
    return code;
}

static long now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long)ts.tv_sec * 1000L + ts.tv_nsec / 1000000L;
}

static int parse_double(const char *s, double *out)
{
    char *end = NULL;
    errno = 0;
    *out = strtod(s, &end);
    return (errno != 0 || end == s || *end != '\0') ? -1 : 0;
}

static int parse_long(const char *s, long *out)
{
    char *end = NULL;
    errno = 0;
    *out = strtol(s, &end, 10);
    return (errno != 0 || end == s || *end != '\0') ? -1 : 0;
}

static const char usage[] = "usage: plant_server --model FILE (--connect SOCK | --device TTY) [--airspeed M_S]\n"
                            "       [--plunge0 M] [--pitch0 RAD] [--ticks N] [--reply-timeout-ms MS]\n"
                            "       [--connect-timeout-ms MS] [--ideal-servo] [--log CSV] [--inject FILE]\n"
                            "       [--downlink FILE] [--ic H,ALPHA --preroll-ticks N] [--tick-hz F] [--substeps N]\n"
                            "       [--servo-hz F] [--cam linear|nonlinear] [--friction none|coulomb] [--no-stops]";

static int parse_args(int argc, char **argv, server_opts_t *o)
{
    *o = (server_opts_t){.airspeed_m_s = 0.0, .ticks = 1000, .reply_timeout_ms = 5000, .connect_timeout_ms = 10000};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = (i + 1 < argc) ? argv[i + 1] : NULL;
        int bad = 0;
        if (strcmp(a, "--ideal-servo") == 0) {
            o->ideal_servo = 1;
            continue;
        }
        if (strcmp(a, "--no-stops") == 0) {
            o->no_stops = 1;
            continue;
        }
        if (strcmp(a, "--help") == 0) {
            puts(usage);
            exit(0);
        }
        static const char *const valued[] = {"--model",
                                             "--connect",
                                             "--device",
                                             "--log",
                                             "--airspeed",
                                             "--plunge0",
                                             "--pitch0",
                                             "--ticks",
                                             "--reply-timeout-ms",
                                             "--connect-timeout-ms",
                                             "--inject",
                                             "--downlink",
                                             "--ic",
                                             "--preroll-ticks",
                                             "--tick-hz",
                                             "--substeps",
                                             "--servo-hz",
                                             "--cam",
                                             "--friction"};
        bool known = false;
        for (size_t j = 0; j < sizeof valued / sizeof valued[0]; j++) known |= strcmp(a, valued[j]) == 0;
        if (!known) {
            return fail(EXIT_USAGE, "unknown option %s (see --help)%s", a, "");
        }
        if (v == NULL) {
            return fail(EXIT_USAGE, "%s needs a value%s", a, "");
        }
        if (strcmp(a, "--model") == 0)
            o->model = v;
        else if (strcmp(a, "--connect") == 0)
            o->connect = v;
        else if (strcmp(a, "--device") == 0)
            o->device = v;
        else if (strcmp(a, "--log") == 0)
            o->log = v;
        else if (strcmp(a, "--airspeed") == 0)
            bad = parse_double(v, &o->airspeed_m_s) || o->airspeed_m_s < 0.0;
        else if (strcmp(a, "--plunge0") == 0)
            bad = parse_double(v, &o->plunge0_m);
        else if (strcmp(a, "--pitch0") == 0)
            bad = parse_double(v, &o->pitch0_rad);
        else if (strcmp(a, "--ticks") == 0)
            bad = parse_long(v, &o->ticks) || o->ticks < 1;
        else if (strcmp(a, "--reply-timeout-ms") == 0)
            bad = parse_long(v, &o->reply_timeout_ms) || o->reply_timeout_ms < 1;
        else if (strcmp(a, "--connect-timeout-ms") == 0)
            bad = parse_long(v, &o->connect_timeout_ms) || o->connect_timeout_ms < 0;
        else if (strcmp(a, "--inject") == 0)
            o->inject = v;
        else if (strcmp(a, "--downlink") == 0)
            o->downlink = v;
        else if (strcmp(a, "--ic") == 0) {
            char buf[128];
            char *comma = NULL;
            bad = strlen(v) >= sizeof buf;
            if (!bad) {
                strcpy(buf, v);
                comma = strchr(buf, ',');
            }
            bad = bad || comma == NULL;
            if (!bad) {
                *comma = '\0';
                bad = parse_double(buf, &o->ic_h_m) || parse_double(comma + 1, &o->ic_alpha_rad) ||
                    fabs(o->ic_h_m) > 0.04 || fabs(o->ic_alpha_rad) > 0.4;
            }
        } else if (strcmp(a, "--preroll-ticks") == 0)
            bad = parse_long(v, &o->preroll_ticks) || o->preroll_ticks < 0;
        else if (strcmp(a, "--tick-hz") == 0)
            bad = parse_double(v, &o->tick_hz) || !(o->tick_hz >= 50.0 && o->tick_hz <= 20000.0);
        else if (strcmp(a, "--substeps") == 0)
            bad = parse_long(v, &o->substeps) || o->substeps < 1 || o->substeps > 1000;
        else if (strcmp(a, "--servo-hz") == 0)
            bad = parse_double(v, &o->servo_hz) || !(o->servo_hz >= 50.0 && o->servo_hz <= 333.0);
        else if (strcmp(a, "--cam") == 0) {
            bad = strcmp(v, "linear") != 0 && strcmp(v, "nonlinear") != 0;
            o->cam_nonlinear = strcmp(v, "nonlinear") == 0;
        } else if (strcmp(a, "--friction") == 0) {
            bad = strcmp(v, "none") != 0 && strcmp(v, "coulomb") != 0;
            o->no_friction = strcmp(v, "none") == 0;
        } else
            return fail(EXIT_USAGE, "unknown option %s (see --help)%s", a, "");
        if (bad) {
            return fail(EXIT_USAGE, "bad value for %s: %s", a, v);
        }
        i++;
    }
    if ((o->ic_h_m != 0.0 || o->ic_alpha_rad != 0.0) && o->preroll_ticks < 1) {
        return fail(EXIT_USAGE, "--ic needs --preroll-ticks N >= 1 (the hand moves the wing there)%s%s", "", "");
    }
    if (o->model == NULL || (o->connect == NULL) == (o->device == NULL)) {
        return fail(EXIT_USAGE, "need --model and exactly one of --connect/--device (see --help)%s%s", "", "");
    }
    return 0;
}

static int open_link(const server_opts_t *o, int *fd_out)
{
    if (o->device != NULL) {
        int fd = open(o->device, O_RDWR | O_NOCTTY);
        if (fd < 0) {
            return fail(EXIT_SETUP, "cannot open %s: %s", o->device, strerror(errno));
        }
        struct termios t;
        if (tcgetattr(fd, &t) == 0) { /* a tty or pty: raw 8-bit; baud matters only on a bench board */
            cfmakeraw(&t);
            cfsetspeed(&t, B115200);
            tcsetattr(fd, TCSANOW, &t);
        }
        *fd_out = fd;
        return 0;
    }
    struct sockaddr_un addr = {.sun_family = AF_UNIX};
    if (strlen(o->connect) >= sizeof addr.sun_path) {
        return fail(EXIT_USAGE, "socket path too long: %s%s", o->connect, "");
    }
    strcpy(addr.sun_path, o->connect);
    long deadline = now_ms() + o->connect_timeout_ms;
    for (;;) { /* QEMU creates the socket a moment after it starts */
        int fd = socket(AF_UNIX, SOCK_STREAM, 0);
        if (fd < 0) {
            return fail(EXIT_SETUP, "socket: %s%s", strerror(errno), "");
        }
        if (connect(fd, (const struct sockaddr *)&addr, sizeof addr) == 0) {
            *fd_out = fd;
            return 0;
        }
        int err = errno;
        close(fd);
        if ((err != ENOENT && err != ECONNREFUSED) || now_ms() >= deadline) {
            return fail(EXIT_SETUP, "cannot connect to %s: %s", o->connect, strerror(err));
        }
        struct timespec ts = {.tv_sec = 0, .tv_nsec = 10000000L};
        nanosleep(&ts, NULL);
    }
}

/* Bytes go out SEND_CHUNK at a time: each write is its own socket buffer, freed when the peer
 * has read all of it, so the unsent count (TIOCOUTQ) shrinks as the firmware takes a tick's
 * bytes and await_actuator sees its progress (see "Timeouts" above). */
#define SEND_CHUNK       64u
#define PROGRESS_POLL_MS 20

static int write_all(int fd, const uint8_t *buf, size_t len)
{
    while (len > 0) {
        ssize_t n = write(fd, buf, len < SEND_CHUNK ? len : SEND_CHUNK);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return -1;
        buf += n;
        len -= (size_t)n;
    }
    return 0;
}

/* What the link still holds of our bytes, not yet taken by the peer (a socket's send queue in
 * bytes of buffer, a tty's output queue), or -1 where the kernel does not say. */
static long unsent(int fd)
{
    int q = 0;
    return ioctl(fd, TIOCOUTQ, &q) == 0 ? (long)q : -1L;
}

typedef struct {
    int fd;
    proto_rx_state_t rx;
    proto_params_t params;
    uint8_t in[4096];
    size_t in_len, in_pos;
    uint64_t other_frames;
    uint64_t bytes_in; /* every byte received from the firmware */
    long unsent;       /* unsent() at the last look, -1 unknown */
    FILE *downlink;    /* raw copy of every received byte, or NULL */
    int downlink_err;
} link_t;

/* The operator's frames: {u32 tick, u32 len, bytes}, loaded whole (a few KiB per gain set). */
typedef struct {
    uint8_t *data;
    size_t len, pos;
} inject_t;

static int read_u32le(const inject_t *in, size_t at, uint32_t *v)
{
    if (at + 4u > in->len) return -1;
    const uint8_t *p = in->data + at;
    *v = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
    return 0;
}

/* Check every record once, so a bad file fails before the run starts. */
static int inject_load(const char *path, inject_t *in)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) return fail(EXIT_SETUP, "cannot read %s: %s", path, strerror(errno));
    size_t cap = 0;
    for (;;) {
        if (in->len == cap) {
            cap = cap ? 2u * cap : 65536u;
            uint8_t *d = realloc(in->data, cap);
            if (d == NULL) {
                fclose(f);
                return fail(EXIT_SETUP, "%s: out of memory%s", path, "");
            }
            in->data = d;
        }
        size_t n = fread(in->data + in->len, 1, cap - in->len, f);
        in->len += n;
        if (n == 0) break;
    }
    fclose(f);
    uint32_t prev = 0, tick, len;
    for (size_t at = 0; at < in->len; at += 8u + len) {
        if (read_u32le(in, at, &tick) || read_u32le(in, at + 4u, &len) || at + 8u + len > in->len || tick < prev) {
            return fail(EXIT_USAGE, "%s: not an inject file (truncated record or ticks not ascending)%s", path, "");
        }
        prev = tick;
    }
    return 0;
}

/* Next hil_actuator_t: 0 and *out filled, or an exit code. It is missing (EXIT_MISSING) once
 * timeout_ms pass with the firmware taking none of the bytes still unsent, or timeout_ms after
 * it took the last of them: the wait is for the reply, never for the host to deliver a burst. */
static int await_actuator(link_t *l, long timeout_ms, aeroctl_msgs_hil_actuator_t *out)
{
    long last = now_ms(); /* the firmware's last progress through our bytes */
    long queued = unsent(l->fd);
    proto_msg_t msg;
    for (;;) {
        while (l->in_pos < l->in_len) {
            size_t used = 0;
            int got = proto_rx_step(&l->rx, &l->params, l->in + l->in_pos, l->in_len - l->in_pos, &used, &msg);
            l->in_pos += used;
            if (got == 1) {
                if (msg.channel == PROTO_CH_HIL_ACTUATOR) {
                    *out = msg.u.hil_actuator;
                    return 0;
                }
                l->other_frames++;
            }
        }
        l->in_pos = l->in_len = 0;
        const long now = now_ms();
        const long q = unsent(l->fd);
        if (q >= 0 && queued >= 0 && q < queued) last = now;
        queued = q;
        l->unsent = q;
        long left = last + timeout_ms - now;
        if (left <= 0) {
            return EXIT_MISSING;
        }
        /* while bytes wait, look again soon: their being taken moves the deadline */
        if (q > 0 && left > PROGRESS_POLL_MS) left = PROGRESS_POLL_MS;
        struct pollfd p = {.fd = l->fd, .events = POLLIN};
        int pr = poll(&p, 1, (int)left);
        if (pr < 0 && errno == EINTR) continue;
        if (pr < 0) return EXIT_IO;
        if (pr == 0) continue;
        ssize_t n = read(l->fd, l->in, sizeof l->in);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return EXIT_IO;
        l->in_len = (size_t)n;
        l->bytes_in += (uint64_t)n;
        if (l->downlink != NULL && fwrite(l->in, 1, (size_t)n, l->downlink) != (size_t)n) {
            l->downlink_err = 1;
        }
    }
}

int main(int argc, char **argv)
{
    server_opts_t o;
    int rc = parse_args(argc, argv, &o);
    if (rc != 0) return rc;

    char err[256] = "";
    plant_config_t cfg = plant_config_default();
    cfg.servo_ideal = o.ideal_servo;
    if (o.tick_hz > 0.0) cfg.tick_hz = o.tick_hz;
    if (o.substeps > 0) cfg.substeps = (int32_t)o.substeps;
    if (o.servo_hz > 0.0) cfg.pwm_frame_hz = o.servo_hz;
    if (o.cam_nonlinear) cfg.nonlinear_cam = 1;
    if (o.no_friction) cfg.friction = 0;
    if (o.no_stops) cfg.hard_stops = 0;
    static inject_t inject;
    if (o.inject != NULL && (rc = inject_load(o.inject, &inject)) != 0) return rc;
    plant_t *plant = NULL;
    if (plant_create(o.model, &cfg, &plant, err, sizeof err) != 0) {
        return fail(EXIT_SETUP, "%s%s", err, "");
    }
    double x0[PLANT_N_STATES] = {0};
    x0[0] = o.plunge0_m;
    x0[1] = o.pitch0_rad;
    if (plant_set_airspeed_profile(plant, (const double[]){0.0}, &o.airspeed_m_s, 1, PLANT_PROFILE_STEPS) != 0 ||
        plant_set_initial_state(plant, x0) != 0) {
        plant_destroy(plant);
        return fail(EXIT_USAGE, "initial state or airspeed refused by the plant%s%s", "", "");
    }
    FILE *log = NULL;
    if (o.log != NULL && (log = fopen(o.log, "w")) == NULL) {
        plant_destroy(plant);
        return fail(EXIT_SETUP, "cannot write %s: %s", o.log, strerror(errno));
    }
    if (log) {
        fputs("tick,t_s,h_m,alpha_rad,beta_rad,pulse_us,enc_plunge,enc_pitch,h_dot_m_s,"
              "alpha_dot_rad_s,beta_dot_rad_s,zeta_h1,zeta_alpha1,zeta_beta1,zeta_h2,zeta_alpha2,"
              "zeta_beta2,U_mps,servo_latched_rad,plant_flags\n",
              log);
    }

    static link_t link; /* the rx buffer is larger than a comfortable stack frame */
    memset(&link, 0, sizeof link);
    proto_rx_init(&link.rx);
    link.params.rx_direction = PROTO_DIR_DOWN;
    if (o.downlink != NULL && (link.downlink = fopen(o.downlink, "wb")) == NULL) {
        if (log) fclose(log);
        plant_destroy(plant);
        return fail(EXIT_SETUP, "cannot write %s: %s", o.downlink, strerror(errno));
    }
    const long t_start = now_ms();
    rc = open_link(&o, &link.fd);
    const long t_connected = now_ms();
    if (rc != 0) {
        if (log) fclose(log);
        plant_destroy(plant);
        return rc;
    }

    char a[64], b[64];
    uint8_t frame[PROTO_WIRE_MAX];
    aeroctl_msgs_hil_actuator_t hello;
    int hw = await_actuator(&link, o.connect_timeout_ms > 0 ? o.connect_timeout_ms : 1, &hello);
    if (hw == EXIT_MISSING) {
        rc = fail(hw, "no ready frame (hil_actuator_t tick -1) from the firmware%s%s", "", "");
    } else if (hw != 0) {
        rc = fail(hw, "link closed before the firmware was ready%s%s", "", "");
    } else if (hello.tick != -1) {
        snprintf(a, sizeof a, "%" PRId64, hello.tick);
        rc = fail(EXIT_MISMATCH, "tick mismatch: expected the ready frame (tick -1), got tick %s%s", a, "");
    }
    const long t_ready = now_ms();
    long slowest_ms = 0, slowest_tick = -1; /* host time from a sensor frame to its reply */
    for (long k = 0; k < o.ticks && rc == 0; k++) {
        /* the hand, as every program that releases the wing moves it (hostsim's one copy) */
        (void)plant_hand_preroll(plant, k, o.preroll_ticks, cfg.tick_hz, o.ic_h_m, o.ic_alpha_rad);
        while (inject.pos < inject.len) {
            uint32_t itick = 0, ilen = 0;
            (void)read_u32le(&inject, inject.pos, &itick);
            (void)read_u32le(&inject, inject.pos + 4u, &ilen);
            if ((long)itick > k) break;
            if ((long)itick == k && write_all(link.fd, inject.data + inject.pos + 8u, ilen) != 0) {
                snprintf(a, sizeof a, "%ld", k);
                rc = fail(EXIT_IO, "link closed while sending the operator's frames of tick %s%s", a, "");
                break;
            }
            inject.pos += 8u + ilen;
        }
        if (rc != 0) break;
        uint16_t counts[PLANT_ENC_COUNT];
        plant_read_encoders(plant, counts);
        /* the log pairs the state of tick k (what these counts read) with the firmware's
         * telemetry of tick k, as the host runner's records do; the flags are the step's */
        double x[PLANT_N_STATES];
        plant_get_state(plant, x);
        const double t_k = plant_time_s(plant);
        proto_msg_t m = {.channel = PROTO_CH_HIL_SENSOR};
        m.u.hil_sensor.tick = k;
        m.u.hil_sensor.enc_raw_counts[0] = counts[0];
        m.u.hil_sensor.enc_raw_counts[1] = counts[1];
        int n = proto_encode_frame(&link.params, &m, 0, frame, sizeof frame);
        const long t_sent = now_ms();
        const uint64_t bytes_before = link.bytes_in;
        if (n < 0 || write_all(link.fd, frame, (size_t)n) != 0) {
            snprintf(a, sizeof a, "%ld", k);
            rc = fail(EXIT_IO, "link closed while sending tick %s%s", a, "");
            break;
        }
        aeroctl_msgs_hil_actuator_t act;
        int w = await_actuator(&link, o.reply_timeout_ms, &act);
        snprintf(a, sizeof a, "%ld", k);
        if (w == 0 && now_ms() - t_sent > slowest_ms) {
            slowest_ms = now_ms() - t_sent;
            slowest_tick = k;
        }
        if (w == EXIT_MISSING) {
            char why[200];
            snprintf(why, sizeof why,
                     "%s %ld ms; %" PRIu64 " bytes from the firmware since it was "
                     "sent; ready frame %ld ms after connecting, %ld ms after start",
                     link.unsent > 0 ? "the firmware took none of its last bytes for" : "no hil_actuator_t within",
                     o.reply_timeout_ms, link.bytes_in - bytes_before, t_ready - t_connected, t_ready - t_start);
            rc = fail(w, "missing or late reply to tick %s (%s)", a, why);
        } else if (w != 0) {
            rc = fail(w, "link closed while waiting for the reply to tick %s%s", a, "");
        } else if (act.tick != (int64_t)k) {
            snprintf(b, sizeof b, "%" PRId64, act.tick);
            rc = fail(EXIT_MISMATCH, "tick mismatch: sent tick %s, reply is for tick %s", a, b);
        } else if (plant_write_servo_pulse_us(plant, (double)act.servo_pulse_us) != 0 || plant_step(plant) != 0) {
            snprintf(b, sizeof b, "%g", (double)act.servo_pulse_us);
            rc = fail(EXIT_MISMATCH, "plant refused the pulse of tick %s: %s us", a, b);
        } else if (log) {
            fprintf(log, "%ld,%.17g,%.17g,%.17g,%.17g,%.17g,%u,%u", k, t_k, x[0], x[1], x[2],
                    (double)act.servo_pulse_us, counts[0], counts[1]);
            for (int i = 3; i < PLANT_N_STATES; i++) fprintf(log, ",%.17g", x[i]);
            fprintf(log, ",%.17g,%.17g,%u\n", plant_airspeed_mps(plant), plant_servo_command_rad(plant),
                    (unsigned)plant_get_flags(plant));
        }
    }
    if (rc == 0 && link.downlink != NULL) {
        /* the firmware's last frames (e.g. the ack of a test-end command) follow the last
         * reply: keep capturing until it closes the link or stays silent for 2 s */
        for (;;) {
            struct pollfd pf = {.fd = link.fd, .events = POLLIN};
            if (poll(&pf, 1, 2000) <= 0) break;
            ssize_t n = read(link.fd, link.in, sizeof link.in);
            if (n <= 0) break;
            if (fwrite(link.in, 1, (size_t)n, link.downlink) != (size_t)n) link.downlink_err = 1;
        }
    }
    if (rc == 0) {
        uint64_t dropped = 0;
        for (int e = 0; e < PROTO_ERR_COUNT; e++) dropped += link.rx.counters.err[e];
        fprintf(stderr,
                "plant_server: %ld ticks in lockstep, %" PRIu64 " other frames, %" PRIu64
                " frames dropped; ready frame %ld ms after connecting (%ld ms after start), slowest "
                "reply %ld ms (tick %ld)\n",
                o.ticks, link.other_frames, dropped, t_ready - t_connected, t_ready - t_start, slowest_ms,
                slowest_tick);
    }
    close(link.fd);
    if (link.downlink != NULL && (fclose(link.downlink) != 0 || link.downlink_err) && rc == 0) {
        rc = fail(EXIT_IO, "write error on %s%s", o.downlink, "");
    }
    free(inject.data);
    if (log) fclose(log);
    plant_destroy(plant);
    return rc;
}
