/* board_host.h: the host board's extras beyond board.h: where encoder counts and servo pulses go, pacing, link fds, flash file. */
#ifndef AEROCTL_BOARD_HOST_H
#define AEROCTL_BOARD_HOST_H

#include <stdint.h>

#include "board.h"
#include "plant.h"

/* Each of the two gain slots (a file or RAM): room for one gains record. */
#define BOARD_HOST_GAIN_SLOT_BYTES 32768u
/* The replay-floor region (firmware/core/replay_store.h): 256 records, after the gain slots.
 * Flash file layout: slot A at 0, slot B at 32768, replay region at 65536 (69632 bytes in all;
 * an older 64 KiB file gets an erased region appended). */
#define BOARD_HOST_REPLAY_BYTES  4096u
#define BOARD_HOST_REPLAY_OFFSET (BOARD_GAIN_SLOT_COUNT * BOARD_HOST_GAIN_SLOT_BYTES)


typedef enum {
    BOARD_HOST_LOCKSTEP = 0, /* board_wait_tick() returns at once: as fast as the CPU allows */
    BOARD_HOST_REALTIME,     /* board_wait_tick() sleeps to the next wall-clock tick */
    BOARD_HOST_PACING_COUNT
} board_host_pacing_t;

typedef struct {
    /* the plant side of the board: hostsim's encoders and servo input, called directly (the
     * runner's link-time optimisation inlines them into its tick); NULL: the encoders read 0
     * and pulses go nowhere */
    plant_t *plant;
    board_host_pacing_t pacing;
    int link_rx_fd; /* -1: no link */
    int link_tx_fd;
    const char *flash_path; /* file holding the two gain slots and the replay region; NULL: RAM only */
    /* Link flow control (as RTS/CTS on a serial line): > 0, board_write_link_bytes() waits up to
     * this long for the reader to take the bytes, so the tick stops instead of the outbox
     * overflowing while the reader is behind; then it gives up (the core drops and flags it as
     * without flow control). 0: never waits (a UART without flow control). */
    int link_flow_control_ms;
} board_host_setup_t;

/* Call before board_init(). */
void board_host_configure(const board_host_setup_t *setup);

/* Fault hook: at board tick `at_tick`, board_wait_tick() reports `missed` overrun ticks, as if
 * the previous step had been that slow. Up to 16 injections. */
int board_host_inject_overrun(uint32_t at_tick, uint32_t missed);

/* Power-loss hook (gain slots only; replay-region writes do not count and are not cut: the
 * core's tests cut those): after `bytes` more bytes of gain-slot writes (erase counts as writing the
 * whole slot of 0xFF at once, i.e. erase is atomic), the board "loses power": the write is cut
 * at that byte and the process exits with status 75. -1 disables. */
void board_host_power_loss_after(int64_t bytes);

/* Realtime pacing: wake-ups more than a tick late because the OS ran something else; they are
 * not overruns (the step's own work was on time) and are not reported to the core. */
uint32_t board_host_late_wakeups(void);
/* Real-time pacing: steps whose thread CPU time exceeded a period (host diagnostic only). */
uint32_t board_host_slow_steps(void);

/* Link flow control: writes that had to wait for the reader, and those that gave up. */
uint32_t board_host_flow_waits(void);
uint32_t board_host_flow_timeouts(void);

/* Last pulse written [ns] (after clamping). */
uint32_t board_host_last_pulse_ns(void);

#endif
