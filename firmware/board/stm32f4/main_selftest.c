/* main_selftest.c: board self-test image: a line-command interpreter on the link that exercises every board.h call (used by tests/firmware/board/stm32f4). */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "board_stm32f4.h"

/*
 * Protocol: ASCII lines ending in '\n'; each command answers one line. Boot prints
 * "aeroctl-selftest ready" and an info line. Commands:
 *   ping                         -> pong
 *   info                         -> info emulated=E gain=flash|ram clock_hz=N slot_bytes=N
 *   enc                          -> enc PLUNGE PITCH
 *   servo NS                     -> servo rc=R ccr=N period=N
 *   frame HZ                     -> frame rc=R ccr=N period=N
 *   tick N                       -> tick n=N us=ELAPSED missed=M
 *   gerase SLOT                  -> gerase rc=R
 *   gwrite SLOT OFFSET HEX       -> gwrite rc=R
 *   gread SLOT OFFSET LEN        -> gread rc=R HEX
 *   echo N                       -> the next N raw bytes come back verbatim, then "echo done"
 *   dropped                      -> dropped N
 *   exit CODE                    -> board_exit(CODE)
 *   fatal                        -> board_fatal("selftest")
 *   fault                        -> executes UDF: HardFault
 * rc is 0 or a negative board_err_t (board.h); unknown commands answer "err ...".
 */

#define LINE_MAX_BYTES 160u

typedef struct {
    char line[LINE_MAX_BYTES];
    size_t line_len;
    bool line_overflow;
    uint32_t echo_left;  /* raw bytes still to echo */
    uint8_t pending[64]; /* echo bytes read but not yet accepted by the tx ring */
    size_t pending_len;
    uint32_t tick_left; /* "tick N" in progress */
    uint32_t tick_n;
    uint32_t tick_missed;
    uint64_t tick_start_us;
} selftest_state_t;

/* ---- tiny formatting (no printf: newlib's pulls in more than this image needs) ---- */

typedef struct {
    char buf[LINE_MAX_BYTES * 2u + 64u];
    size_t len;
} out_t;

static void out_str(out_t *o, const char *s)
{
    while (*s != '\0' && o->len < sizeof o->buf) {
        o->buf[o->len++] = *s++;
    }
}

static void out_u64(out_t *o, uint64_t v)
{
    char tmp[21];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u);
    while (n > 0 && o->len < sizeof o->buf) {
        o->buf[o->len++] = tmp[--n];
    }
}

static void out_i32(out_t *o, int32_t v)
{
    if (v < 0) {
        out_str(o, "-");
        out_u64(o, (uint64_t)(-(int64_t)v));
    } else {
        out_u64(o, (uint64_t)v);
    }
}

static void out_hex(out_t *o, const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n && o->len + 2u <= sizeof o->buf; i++) {
        o->buf[o->len++] = "0123456789abcdef"[p[i] >> 4];
        o->buf[o->len++] = "0123456789abcdef"[p[i] & 0xFu];
    }
}

/* Blocking send, fine for a self-test reply: waits tick by tick while the ring is full. */
static void out_send(out_t *o)
{
    out_str(o, "\n");
    size_t done = 0;
    while (done < o->len) {
        done += board_write_link_bytes((const uint8_t *)o->buf + done, o->len - done);
        if (done < o->len) {
            (void)board_wait_tick();
        }
    }
    o->len = 0;
}

/* ---- parsing ---- */

static const char *skip_spaces(const char *p)
{
    while (*p == ' ') {
        p++;
    }
    return p;
}

static bool parse_u32(const char **pp, uint32_t *v)
{
    const char *p = skip_spaces(*pp);
    uint64_t acc = 0;
    if (*p < '0' || *p > '9') {
        return false;
    }
    while (*p >= '0' && *p <= '9') {
        acc = acc * 10u + (uint64_t)(*p - '0');
        if (acc > 0xFFFFFFFFu) {
            return false;
        }
        p++;
    }
    *pp = p;
    *v = (uint32_t)acc;
    return true;
}

static int hex_nibble(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

static bool starts_with(const char *s, const char *word)
{
    size_t n = strlen(word);
    return strncmp(s, word, n) == 0 && (s[n] == '\0' || s[n] == ' ');
}

static void reply_pwm(out_t *o, const char *name, int rc)
{
    board_stm32f4_pwm_t pwm;
    board_stm32f4_read_pwm(&pwm);
    out_str(o, name);
    out_str(o, " rc=");
    out_i32(o, rc);
    out_str(o, " ccr=");
    out_u64(o, pwm.compare_ticks);
    out_str(o, " period=");
    out_u64(o, pwm.period_ticks);
    out_send(o);
}

static void run_command(selftest_state_t *st, const char *cmd)
{
    out_t o = {.len = 0};
    const char *p = cmd;
    uint32_t a = 0;
    uint32_t b = 0;
    if (strcmp(cmd, "ping") == 0) {
        out_str(&o, "pong");
        out_send(&o);
    } else if (strcmp(cmd, "info") == 0) {
        board_info_t info;
        board_get_info(&info);
        out_str(&o, "info emulated=");
        out_u64(&o, info.emulated ? 1u : 0u);
        out_str(&o, info.gain_flash ? " gain=flash" : " gain=ram");
        out_str(&o, " clock_hz=");
        out_u64(&o, info.core_clock_hz);
        out_str(&o, " slot_bytes=");
        out_u64(&o, board_get_gain_slot_bytes());
        out_send(&o);
    } else if (strcmp(cmd, "enc") == 0) {
        uint16_t counts[BOARD_ENC_COUNT];
        board_read_encoder_counts(counts);
        out_str(&o, "enc ");
        out_u64(&o, counts[BOARD_ENC_PLUNGE]);
        out_str(&o, " ");
        out_u64(&o, counts[BOARD_ENC_PITCH]);
        out_send(&o);
    } else if (starts_with(cmd, "servo") && (p += 5, parse_u32(&p, &a))) {
        reply_pwm(&o, "servo", board_write_servo_pulse_ns(a));
    } else if (starts_with(cmd, "frame") && (p += 5, parse_u32(&p, &a))) {
        reply_pwm(&o, "frame", board_set_pwm_frame_hz(a));
    } else if (starts_with(cmd, "tick") && (p += 4, parse_u32(&p, &a)) && a > 0u) {
        st->tick_left = a;
        st->tick_n = a;
        st->tick_missed = 0;
        st->tick_start_us = board_get_time_us();
    } else if (starts_with(cmd, "gerase") && (p += 6, parse_u32(&p, &a))) {
        out_str(&o, "gerase rc=");
        out_i32(&o, board_erase_gain_slot((board_gain_slot_t)a));
        out_send(&o);
    } else if (starts_with(cmd, "gwrite") && (p += 6, parse_u32(&p, &a)) && parse_u32(&p, &b)) {
        uint8_t data[64];
        size_t n = 0;
        p = skip_spaces(p);
        while (p[0] != '\0' && p[1] != '\0' && n < sizeof data && hex_nibble(p[0]) >= 0 && hex_nibble(p[1]) >= 0) {
            data[n++] = (uint8_t)(hex_nibble(p[0]) << 4 | hex_nibble(p[1]));
            p += 2;
        }
        out_str(&o, "gwrite rc=");
        if (*p != '\0') {
            out_str(&o, "bad-hex");
        } else {
            out_i32(&o, board_write_gain_slot((board_gain_slot_t)a, b, data, (uint32_t)n));
        }
        out_send(&o);
    } else if (starts_with(cmd, "gread") && (p += 5, parse_u32(&p, &a)) && parse_u32(&p, &b)) {
        uint32_t len = 0;
        uint8_t data[64];
        if (!parse_u32(&p, &len) || len > sizeof data) {
            len = sizeof data + 1u; /* too long: let the board not be asked at all */
        }
        int rc = len <= sizeof data ? board_read_gain_slot((board_gain_slot_t)a, b, data, len) : -BOARD_ERR_ARG;
        out_str(&o, "gread rc=");
        out_i32(&o, rc);
        out_str(&o, " ");
        if (rc == 0) {
            out_hex(&o, data, len);
        }
        out_send(&o);
    } else if (starts_with(cmd, "echo") && (p += 4, parse_u32(&p, &a))) {
        st->echo_left = a;
        if (a == 0u) {
            out_str(&o, "echo done");
            out_send(&o);
        }
    } else if (strcmp(cmd, "dropped") == 0) {
        out_str(&o, "dropped ");
        out_u64(&o, board_get_link_rx_dropped());
        out_send(&o);
    } else if (starts_with(cmd, "exit") && (p += 4, parse_u32(&p, &a))) {
        board_exit((int)a);
    } else if (strcmp(cmd, "fatal") == 0) {
        board_fatal("selftest");
    } else if (strcmp(cmd, "fault") == 0) {
        __asm__ volatile("udf #0");
    } else {
        out_str(&o, "err unknown command: ");
        out_str(&o, cmd);
        out_send(&o);
    }
}

/* Echo with backpressure: read only what the tx ring can take next. */
static void echo_step(selftest_state_t *st)
{
    if (st->pending_len > 0u) {
        size_t n = board_write_link_bytes(st->pending, st->pending_len);
        memmove(st->pending, st->pending + n, st->pending_len - n);
        st->pending_len -= n;
        if (st->pending_len > 0u) {
            return;
        }
    }
    while (st->echo_left > 0u) {
        size_t want = st->echo_left < sizeof st->pending ? st->echo_left : sizeof st->pending;
        size_t got = board_read_link_bytes(st->pending, want);
        if (got == 0u) {
            return;
        }
        st->echo_left -= (uint32_t)got;
        size_t n = board_write_link_bytes(st->pending, got);
        memmove(st->pending, st->pending + n, got - n);
        st->pending_len = got - n;
        if (st->pending_len > 0u) {
            return;
        }
    }
    out_t o = {.len = 0};
    out_str(&o, "echo done");
    out_send(&o);
}

static void selftest_step(selftest_state_t *st, uint32_t missed)
{
    if (st->tick_left > 0u) {
        st->tick_missed += missed;
        if (--st->tick_left == 0u) {
            out_t o = {.len = 0};
            out_str(&o, "tick n=");
            out_u64(&o, st->tick_n);
            out_str(&o, " us=");
            out_u64(&o, board_get_time_us() - st->tick_start_us);
            out_str(&o, " missed=");
            out_u64(&o, st->tick_missed);
            out_send(&o);
        }
        return;
    }
    if (st->echo_left > 0u || st->pending_len > 0u) {
        echo_step(st);
        return;
    }
    uint8_t byte;
    while (st->echo_left == 0u && st->tick_left == 0u && board_read_link_bytes(&byte, 1u) == 1u) {
        if (byte == '\r') {
            continue;
        }
        if (byte != '\n') {
            if (st->line_len + 1u < LINE_MAX_BYTES) {
                st->line[st->line_len++] = (char)byte;
            } else {
                st->line_overflow = true;
            }
            continue;
        }
        st->line[st->line_len] = '\0';
        if (st->line_overflow) {
            out_t o = {.len = 0};
            out_str(&o, "err line too long");
            out_send(&o);
        } else if (st->line_len > 0u) {
            run_command(st, st->line);
        }
        st->line_len = 0;
        st->line_overflow = false;
    }
}

int main(void)
{
    const board_config_t cfg = BOARD_CONFIG_DEFAULT;
    int rc = board_init(&cfg);
    if (rc != 0) {
        board_fatal(board_err_name((board_err_t)-rc));
    }
    selftest_state_t st;
    memset(&st, 0, sizeof st);
    run_command(&st, "info");
    out_t o = {.len = 0};
    out_str(&o, "aeroctl-selftest ready");
    out_send(&o);
    for (;;) {
        uint32_t missed = board_wait_tick();
        selftest_step(&st, missed);
    }
}
