/* board_host.c: the host board: board.h on a PC, against hostsim (encoders, servo), a file (gain slots, replay region) and fds (link). */
#define _POSIX_C_SOURCE 200809L
#include "board_host.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define SLOT_BYTES   BOARD_HOST_GAIN_SLOT_BYTES
#define MAX_OVERRUNS 16

/* The board is a singleton by nature (one machine); its state lives here, not in the core. */
static struct {
    board_host_setup_t setup;
    board_config_t cfg;
    uint32_t tick;
    uint32_t last_pulse_ns;
    uint32_t rx_dropped;
    uint8_t flash[BOARD_GAIN_SLOT_COUNT][SLOT_BYTES];
    uint8_t replay[BOARD_HOST_REPLAY_BYTES]; /* at BOARD_HOST_REPLAY_OFFSET in the file */
    int flash_fd;
    int64_t power_budget;   /* < 0: no power loss */
    struct timespec next;   /* realtime pacing deadline */
    struct timespec boot;   /* board_init time: board_get_time_us() counts from it */
    struct timespec wake;   /* thread CPU time when the current step started (realtime) */
    uint32_t late_wakeups;  /* wake-ups later than a period (OS scheduling) */
    uint32_t slow_steps;    /* steps whose thread CPU time exceeded the period */
    uint32_t flow_waits;    /* link writes that waited for the reader (flow control) */
    uint32_t flow_timeouts; /* ... and gave up after link_flow_control_ms */
    struct {
        uint32_t at, missed;
    } overrun[MAX_OVERRUNS];
    int n_overrun;
    int configured;
} g = {.flash_fd = -1, .power_budget = -1};

void board_host_configure(const board_host_setup_t *setup)
{
    /* a new board for each scenario (a batch runs many in one process): nothing injected into
     * or counted by the one before carries over; board_init erases the flash images */
    if (g.flash_fd >= 0) close(g.flash_fd);
    g.flash_fd = -1;
    g.power_budget = -1;
    g.n_overrun = 0;
    g.tick = g.last_pulse_ns = g.rx_dropped = 0;
    g.late_wakeups = g.slow_steps = g.flow_waits = g.flow_timeouts = 0;
    g.setup = *setup;
    g.configured = 1;
}

int board_host_inject_overrun(uint32_t at_tick, uint32_t missed)
{
    if (g.n_overrun >= MAX_OVERRUNS) return -BOARD_ERR_ARG;
    g.overrun[g.n_overrun].at = at_tick;
    g.overrun[g.n_overrun].missed = missed;
    g.n_overrun++;
    return 0;
}

void board_host_power_loss_after(int64_t bytes) { g.power_budget = bytes; }

uint32_t board_host_last_pulse_ns(void) { return g.last_pulse_ns; }

static void set_nonblocking(int fd)
{
    if (fd < 0) return;
    int fl = fcntl(fd, F_GETFL);
    if (fl >= 0) (void)fcntl(fd, F_SETFL, fl | O_NONBLOCK);
}

/* Read len bytes at `at` into buf (pre-filled with 0xFF); a new or short file gets the rest
 * written as erased flash. */
static int flash_load(int fd, uint8_t *buf, size_t len, off_t at)
{
    ssize_t n = pread(fd, buf, len, at);
    if (n < 0) return -BOARD_ERR_FLASH;
    if ((size_t)n < len && pwrite(fd, buf + n, len - (size_t)n, at + n) != (ssize_t)(len - (size_t)n))
        return -BOARD_ERR_FLASH;
    return 0;
}

static int flash_open(const char *path)
{
    memset(g.flash, 0xFF, sizeof g.flash);
    memset(g.replay, 0xFF, sizeof g.replay);
    if (!path) return 0;
    int fd = open(path, O_RDWR | O_CREAT, 0644);
    if (fd < 0) return -BOARD_ERR_FLASH;
    if (flash_load(fd, (uint8_t *)g.flash, sizeof g.flash, 0) != 0 ||
        flash_load(fd, g.replay, sizeof g.replay, (off_t)BOARD_HOST_REPLAY_OFFSET) != 0) {
        close(fd);
        return -BOARD_ERR_FLASH;
    }
    g.flash_fd = fd;
    return 0;
}

int board_init(const board_config_t *cfg)
{
    if (!cfg || cfg->tick_hz == 0 || cfg->pwm_frame_hz < BOARD_PWM_FRAME_MIN_HZ ||
        cfg->pwm_frame_hz > BOARD_PWM_FRAME_MAX_HZ || cfg->pulse_min_ns >= cfg->pulse_max_ns ||
        cfg->pulse_neutral_ns < cfg->pulse_min_ns || cfg->pulse_neutral_ns > cfg->pulse_max_ns)
        return -BOARD_ERR_ARG;
    if (cfg->input_mode != BOARD_INPUT_ENCODER) return -BOARD_ERR_UNSUPPORTED;
    if (!g.configured) return -BOARD_ERR_ARG;
    g.cfg = *cfg;
    g.tick = 0;
    set_nonblocking(g.setup.link_rx_fd);
    set_nonblocking(g.setup.link_tx_fd);
    int rc = flash_open(g.setup.flash_path);
    if (rc) return rc;
    clock_gettime(CLOCK_MONOTONIC, &g.next);
    g.boot = g.next;
    (void)board_write_servo_pulse_ns(cfg->pulse_neutral_ns);
    return 0;
}

void board_get_info(board_info_t *info)
{
    *info = (board_info_t){0};
    info->emulated = true;
    info->gain_flash = g.flash_fd >= 0;
    info->core_clock_hz = 0;
    info->gain_slot_bytes = SLOT_BYTES;
}

void board_read_encoder_counts(uint16_t counts[BOARD_ENC_COUNT])
{
    if (g.setup.plant) {
        plant_read_encoders(g.setup.plant, counts);
    } else {
        counts[0] = counts[1] = 0;
    }
}

int board_write_servo_pulse_ns(uint32_t pulse_ns)
{
    int clamped = 0;
    if (pulse_ns < g.cfg.pulse_min_ns) {
        pulse_ns = g.cfg.pulse_min_ns;
        clamped = 1;
    }
    if (pulse_ns > g.cfg.pulse_max_ns) {
        pulse_ns = g.cfg.pulse_max_ns;
        clamped = 1;
    }
    g.last_pulse_ns = pulse_ns;
    if (g.setup.plant) (void)plant_write_servo_pulse_ns(g.setup.plant, pulse_ns);
    return clamped;
}

int board_set_pwm_frame_hz(uint32_t frame_hz)
{
    if (frame_hz < BOARD_PWM_FRAME_MIN_HZ || frame_hz > BOARD_PWM_FRAME_MAX_HZ) return -BOARD_ERR_ARG;
    g.cfg.pwm_frame_hz = frame_hz;
    return 0;
}

size_t board_read_link_bytes(uint8_t *buf, size_t cap)
{
    if (g.setup.link_rx_fd < 0 || cap == 0) return 0;
    ssize_t n = read(g.setup.link_rx_fd, buf, cap);
    return n > 0 ? (size_t)n : 0;
}

static int64_t mono_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000 + t.tv_nsec / 1000000;
}

size_t board_write_link_bytes(const uint8_t *buf, size_t len)
{
    if (g.setup.link_tx_fd < 0 || len == 0) return len; /* no link: bytes go nowhere */
    ssize_t n = write(g.setup.link_tx_fd, buf, len);
    size_t done = n > 0 ? (size_t)n : 0;
    if (done == len || g.setup.link_flow_control_ms <= 0) return done;
    /* Flow control: wait for the reader. A signal (SIGTERM) ends the wait so the loop can stop. */
    g.flow_waits++;
    const int64_t end = mono_ms() + g.setup.link_flow_control_ms;
    for (int64_t left = g.setup.link_flow_control_ms; done < len && left > 0; left = end - mono_ms()) {
        struct pollfd p = {.fd = g.setup.link_tx_fd, .events = POLLOUT};
        int r = poll(&p, 1, (int)left);
        if (r < 0 || (r > 0 && (p.revents & (POLLERR | POLLNVAL)))) return done;
        if (r == 0) break;
        n = write(g.setup.link_tx_fd, buf + done, len - done);
        if (n > 0)
            done += (size_t)n;
        else if (n < 0 && errno != EAGAIN && errno != EINTR)
            return done;
    }
    if (done < len) g.flow_timeouts++;
    return done;
}

uint32_t board_host_flow_waits(void) { return g.flow_waits; }
uint32_t board_host_flow_timeouts(void) { return g.flow_timeouts; }

uint32_t board_get_link_rx_dropped(void) { return g.rx_dropped; }

static uint32_t take_injected_overrun(uint32_t tick)
{
    uint32_t missed = 0;
    for (int i = 0; i < g.n_overrun; i++)
        if (g.overrun[i].at == tick) missed += g.overrun[i].missed;
    return missed;
}

/* Real-time pacing never reports an overrun to the firmware: a PC cannot judge the MCU's tick
 * budget. A late wake-up (the OS ran something else) is re-anchored and counted in
 * late_wakeups; a step whose thread CPU time exceeded the period is counted in slow_steps. Both
 * are host diagnostics (printed at exit), not firmware overruns: on a VM the thread CPU clock
 * also runs while the hypervisor holds the vCPU, and one hour of a real-time soak met 11 such
 * "slow" steps of a firmware that computes in microseconds, enough to trip it (RELIABILITY F9).
 * The firmware's own tick cost is measured on the target (make tick-cost); overrun handling is
 * tested with injected overruns (board_host_inject_overrun), which report their true count. */
uint32_t board_wait_tick(void)
{
    uint32_t missed = 0;
    if (g.setup.pacing == BOARD_HOST_REALTIME) {
        long period_ns = 1000000000L / (long)g.cfg.tick_hz;
        struct timespec now;
        clock_gettime(CLOCK_MONOTONIC, &now);
        struct timespec cpu;
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cpu);
        if (g.tick > 0) { /* CPU time of the step, so a preemption in the middle does not count */
            int64_t busy = (int64_t)(cpu.tv_sec - g.wake.tv_sec) * 1000000000LL + (cpu.tv_nsec - g.wake.tv_nsec);
            if (busy > period_ns) g.slow_steps++;
        }
        g.next.tv_nsec += period_ns;
        while (g.next.tv_nsec >= 1000000000L) {
            g.next.tv_nsec -= 1000000000L;
            g.next.tv_sec++;
        }
        int64_t late = (int64_t)(now.tv_sec - g.next.tv_sec) * 1000000000LL + (now.tv_nsec - g.next.tv_nsec);
        if (late > period_ns) {
            g.late_wakeups++;
            g.next = now; /* re-anchor instead of bursting to catch up */
        } else if (late < 0) {
            while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &g.next, NULL) == EINTR) {}
        }
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &g.wake);
    }
    g.tick++;
    missed += take_injected_overrun(g.tick);
    return missed;
}

uint32_t board_host_late_wakeups(void) { return g.late_wakeups; }
uint32_t board_host_slow_steps(void) { return g.slow_steps; }

uint32_t board_get_tick_count(void) { return g.tick; }

uint64_t board_get_time_us(void)
{
    if (g.setup.pacing == BOARD_HOST_LOCKSTEP) return (uint64_t)g.tick * 1000000u / g.cfg.tick_hz;
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    int64_t ns = (int64_t)(now.tv_sec - g.boot.tv_sec) * 1000000000LL + (now.tv_nsec - g.boot.tv_nsec);
    return ns > 0 ? (uint64_t)ns / 1000u : 0u; /* since board_init, like a board's uptime */
}

uint32_t board_get_gain_slot_bytes(void) { return SLOT_BYTES; }

static int slot_range(board_gain_slot_t slot, uint32_t offset, uint32_t len)
{
    return (unsigned)slot < BOARD_GAIN_SLOT_COUNT && offset <= SLOT_BYTES && len <= SLOT_BYTES - offset;
}

int board_read_gain_slot(board_gain_slot_t slot, uint32_t offset, uint8_t *buf, uint32_t len)
{
    if (!slot_range(slot, offset, len)) return -BOARD_ERR_ARG;
    memcpy(buf, &g.flash[slot][offset], len);
    return 0;
}

static int flash_persist(board_gain_slot_t slot, uint32_t offset, uint32_t len)
{
    if (g.flash_fd < 0) return 0;
    off_t at = (off_t)slot * SLOT_BYTES + offset;
    if (pwrite(g.flash_fd, &g.flash[slot][offset], len, at) != (ssize_t)len) return -BOARD_ERR_FLASH;
    return 0;
}

static void power_lost(void)
{
    if (g.flash_fd >= 0) fsync(g.flash_fd);
    fprintf(stderr, "board_host: simulated power loss during a gain-slot write\n");
    _exit(75);
}

int board_erase_gain_slot(board_gain_slot_t slot)
{
    if ((unsigned)slot >= BOARD_GAIN_SLOT_COUNT) return -BOARD_ERR_ARG;
    if (g.power_budget == 0) power_lost();
    memset(g.flash[slot], 0xFF, SLOT_BYTES);
    int rc = flash_persist(slot, 0, SLOT_BYTES);
    if (g.power_budget > 0) g.power_budget--; /* an erase is one atomic step */
    return rc;
}

int board_write_gain_slot(board_gain_slot_t slot, uint32_t offset, const uint8_t *buf, uint32_t len)
{
    if (!slot_range(slot, offset, len)) return -BOARD_ERR_ARG;
    for (uint32_t i = 0; i < len; i++)
        if (g.flash[slot][offset + i] != 0xFF) return -BOARD_ERR_NOT_ERASED;
    uint32_t n = len;
    int cut = 0;
    if (g.power_budget >= 0 && (int64_t)n > g.power_budget) {
        n = (uint32_t)g.power_budget;
        cut = 1;
    }
    memcpy(&g.flash[slot][offset], buf, n);
    int rc = flash_persist(slot, offset, n);
    if (g.power_budget >= 0) g.power_budget -= n;
    if (cut) power_lost();
    return rc;
}

/* ---- replay region: plain bytes in RAM, mirrored to the file (no power-loss hook) */

uint32_t board_get_replay_region_bytes(void) { return BOARD_HOST_REPLAY_BYTES; }

static int replay_range(uint32_t offset, uint32_t len)
{
    return offset <= BOARD_HOST_REPLAY_BYTES && len <= BOARD_HOST_REPLAY_BYTES - offset;
}

static int replay_persist(uint32_t offset, uint32_t len)
{
    if (g.flash_fd < 0) return 0;
    off_t at = (off_t)BOARD_HOST_REPLAY_OFFSET + offset;
    return pwrite(g.flash_fd, &g.replay[offset], len, at) == (ssize_t)len ? 0 : -BOARD_ERR_FLASH;
}

int board_read_replay_region(uint32_t offset, uint8_t *buf, uint32_t len)
{
    if (!replay_range(offset, len) || (!buf && len)) return -BOARD_ERR_ARG;
    if (len) memcpy(buf, &g.replay[offset], len);
    return 0;
}

int board_erase_replay_region(void)
{
    memset(g.replay, 0xFF, sizeof g.replay);
    return replay_persist(0, BOARD_HOST_REPLAY_BYTES);
}

int board_write_replay_region(uint32_t offset, const uint8_t *buf, uint32_t len)
{
    if (!replay_range(offset, len) || (!buf && len)) return -BOARD_ERR_ARG;
    for (uint32_t i = 0; i < len; i++)
        if (g.replay[offset + i] != 0xFF) return -BOARD_ERR_NOT_ERASED;
    if (len) memcpy(&g.replay[offset], buf, len);
    return replay_persist(offset, len);
}

_Noreturn void board_exit(int code)
{
    (void)board_write_servo_pulse_ns(g.cfg.pulse_neutral_ns);
    if (g.flash_fd >= 0) fsync(g.flash_fd);
    exit(code);
}

_Noreturn void board_fatal(const char *reason)
{
    fprintf(stderr, "FATAL %s\n", reason ? reason : "(no reason)");
    board_exit(BOARD_EXIT_FATAL);
}
