/* plant_server.c: the rig plant in its own process, in lockstep with a firmware over a serial link (HIL sensor frames out, HIL actuator frames back). */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <poll.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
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
 *      none within --reply-timeout-ms        -> "missing or late reply", exit 3
 *      its tick is not k                     -> "tick mismatch", exit 4
 *   3. write its pulse into the plant, advance the plant one tick.
 * The reply timeout is host time: it only bounds a dead or stuck peer, never the result
 * (the firmware under QEMU -icount waits for each sensor frame, so runs are deterministic).
 * Exit codes: 0 done, 1 usage, 2 model/plant/link setup, 3 missing reply, 4 tick mismatch,
 * 5 link closed or I/O error. Errors are one line on stderr.
 * Log (--log FILE): CSV, one row per tick: tick,t_s,h_m,alpha_rad,beta_rad,pulse_us,enc_plunge,enc_pitch
 * with the plant state after the step and the pulse that drove it.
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

static const char usage[] =
    "usage: plant_server --model FILE (--connect SOCK | --device TTY) [--airspeed M_S]\n"
    "       [--plunge0 M] [--pitch0 RAD] [--ticks N] [--reply-timeout-ms MS]\n"
    "       [--connect-timeout-ms MS] [--ideal-servo] [--log CSV]";

static int parse_args(int argc, char **argv, server_opts_t *o)
{
    *o = (server_opts_t){.airspeed_m_s = 0.0, .ticks = 1000, .reply_timeout_ms = 5000,
                         .connect_timeout_ms = 10000};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = (i + 1 < argc) ? argv[i + 1] : NULL;
        int bad = 0;
        if (strcmp(a, "--ideal-servo") == 0) {
            o->ideal_servo = 1;
            continue;
        }
        if (strcmp(a, "--help") == 0) {
            puts(usage);
            exit(0);
        }
        static const char *const valued[] = {"--model", "--connect", "--device", "--log",
                                             "--airspeed", "--plunge0", "--pitch0", "--ticks",
                                             "--reply-timeout-ms", "--connect-timeout-ms"};
        bool known = false;
        for (size_t j = 0; j < sizeof valued / sizeof valued[0]; j++) known |= strcmp(a, valued[j]) == 0;
        if (!known) {
            return fail(EXIT_USAGE, "unknown option %s (see --help)%s", a, "");
        }
        if (v == NULL) {
            return fail(EXIT_USAGE, "%s needs a value%s", a, "");
        }
        if (strcmp(a, "--model") == 0) o->model = v;
        else if (strcmp(a, "--connect") == 0) o->connect = v;
        else if (strcmp(a, "--device") == 0) o->device = v;
        else if (strcmp(a, "--log") == 0) o->log = v;
        else if (strcmp(a, "--airspeed") == 0) bad = parse_double(v, &o->airspeed_m_s) || o->airspeed_m_s < 0.0;
        else if (strcmp(a, "--plunge0") == 0) bad = parse_double(v, &o->plunge0_m);
        else if (strcmp(a, "--pitch0") == 0) bad = parse_double(v, &o->pitch0_rad);
        else if (strcmp(a, "--ticks") == 0) bad = parse_long(v, &o->ticks) || o->ticks < 1;
        else if (strcmp(a, "--reply-timeout-ms") == 0) bad = parse_long(v, &o->reply_timeout_ms) || o->reply_timeout_ms < 1;
        else if (strcmp(a, "--connect-timeout-ms") == 0) bad = parse_long(v, &o->connect_timeout_ms) || o->connect_timeout_ms < 0;
        else return fail(EXIT_USAGE, "unknown option %s (see --help)%s", a, "");
        if (bad) {
            return fail(EXIT_USAGE, "bad value for %s: %s", a, v);
        }
        i++;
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

static int write_all(int fd, const uint8_t *buf, size_t len)
{
    while (len > 0) {
        ssize_t n = write(fd, buf, len);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return -1;
        buf += n;
        len -= (size_t)n;
    }
    return 0;
}

typedef struct {
    int fd;
    proto_rx_state_t rx;
    proto_params_t params;
    uint8_t in[4096];
    size_t in_len, in_pos;
    uint64_t other_frames;
} link_t;

/* Next hil_actuator_t within timeout_ms: 0 and *out filled, or an exit code. */
static int await_actuator(link_t *l, long timeout_ms, aeroctl_msgs_hil_actuator_t *out)
{
    long deadline = now_ms() + timeout_ms;
    proto_msg_t msg;
    for (;;) {
        while (l->in_pos < l->in_len) {
            size_t used = 0;
            int got = proto_rx_step(&l->rx, &l->params, l->in + l->in_pos, l->in_len - l->in_pos,
                                    &used, &msg);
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
        long left = deadline - now_ms();
        if (left <= 0) {
            return EXIT_MISSING;
        }
        struct pollfd p = {.fd = l->fd, .events = POLLIN};
        int pr = poll(&p, 1, (int)left);
        if (pr < 0 && errno == EINTR) continue;
        if (pr < 0) return EXIT_IO;
        if (pr == 0) return EXIT_MISSING;
        ssize_t n = read(l->fd, l->in, sizeof l->in);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) return EXIT_IO;
        l->in_len = (size_t)n;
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
    plant_t *plant = NULL;
    if (plant_create(o.model, &cfg, &plant, err, sizeof err) != 0) {
        return fail(EXIT_SETUP, "%s%s", err, "");
    }
    double x0[PLANT_N_STATES] = {0};
    x0[0] = o.plunge0_m;
    x0[1] = o.pitch0_rad;
    if (plant_set_airspeed_profile(plant, (const double[]){0.0}, &o.airspeed_m_s, 1,
                                   PLANT_PROFILE_STEPS) != 0 ||
        plant_set_initial_state(plant, x0) != 0) {
        plant_destroy(plant);
        return fail(EXIT_USAGE, "initial state or airspeed refused by the plant%s%s", "", "");
    }
    FILE *log = NULL;
    if (o.log != NULL && (log = fopen(o.log, "w")) == NULL) {
        plant_destroy(plant);
        return fail(EXIT_SETUP, "cannot write %s: %s", o.log, strerror(errno));
    }
    if (log) fputs("tick,t_s,h_m,alpha_rad,beta_rad,pulse_us,enc_plunge,enc_pitch\n", log);

    static link_t link; /* the rx buffer is larger than a comfortable stack frame */
    memset(&link, 0, sizeof link);
    proto_rx_init(&link.rx);
    link.params.rx_direction = PROTO_DIR_DOWN;
    rc = open_link(&o, &link.fd);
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
    for (long k = 0; k < o.ticks && rc == 0; k++) {
        uint16_t counts[PLANT_ENC_COUNT];
        plant_read_encoders(plant, counts);
        proto_msg_t m = {.channel = PROTO_CH_HIL_SENSOR};
        m.u.hil_sensor.tick = k;
        m.u.hil_sensor.enc_raw_counts[0] = counts[0];
        m.u.hil_sensor.enc_raw_counts[1] = counts[1];
        int n = proto_encode_frame(&link.params, &m, 0, frame, sizeof frame);
        if (n < 0 || write_all(link.fd, frame, (size_t)n) != 0) {
            snprintf(a, sizeof a, "%ld", k);
            rc = fail(EXIT_IO, "link closed while sending tick %s%s", a, "");
            break;
        }
        aeroctl_msgs_hil_actuator_t act;
        int w = await_actuator(&link, o.reply_timeout_ms, &act);
        snprintf(a, sizeof a, "%ld", k);
        if (w == EXIT_MISSING) {
            rc = fail(w, "missing or late reply to tick %s (no hil_actuator_t within %s ms)", a,
                      (snprintf(b, sizeof b, "%ld", o.reply_timeout_ms), b));
        } else if (w != 0) {
            rc = fail(w, "link closed while waiting for the reply to tick %s%s", a, "");
        } else if (act.tick != (int64_t)k) {
            snprintf(b, sizeof b, "%" PRId64, act.tick);
            rc = fail(EXIT_MISMATCH, "tick mismatch: sent tick %s, reply is for tick %s", a, b);
        } else if (plant_write_servo_pulse_us(plant, (double)act.servo_pulse_us) != 0 ||
                   plant_step(plant) != 0) {
            snprintf(b, sizeof b, "%g", (double)act.servo_pulse_us);
            rc = fail(EXIT_MISMATCH, "plant refused the pulse of tick %s: %s us", a, b);
        } else if (log) {
            double x[PLANT_N_STATES];
            plant_get_state(plant, x);
            plant_read_encoders(plant, counts);
            fprintf(log, "%ld,%.9g,%.9g,%.9g,%.9g,%.9g,%u,%u\n", k, plant_time_s(plant), x[0], x[1],
                    x[2], (double)act.servo_pulse_us, counts[0], counts[1]);
        }
    }
    if (rc == 0) {
        uint64_t dropped = 0;
        for (int e = 0; e < PROTO_ERR_COUNT; e++) dropped += link.rx.counters.err[e];
        fprintf(stderr, "plant_server: %ld ticks in lockstep, %" PRIu64 " other frames, %" PRIu64
                " frames dropped\n", o.ticks, link.other_frames, dropped);
    }
    close(link.fd);
    if (log) fclose(log);
    plant_destroy(plant);
    return rc;
}
