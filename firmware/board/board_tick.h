/* board_tick.h: the tick loop every firmware main runs (host firmware, host runner, STM32 in
 * encoder and HIL mode): link in, app step, servo out, link out, replay floor, test end. */
#ifndef AEROCTL_BOARD_TICK_H
#define AEROCTL_BOARD_TICK_H

#include <stdbool.h>
#include <stdint.h>

#include "app.h"
#include "board.h"
#include "link.h"
#include "replay_store.h"

/*
 * One tick, the same on every board (board.h call order, link.h tick protocol):
 *
 *     board_tick_sample(&in);               // board_wait_tick, tick count, encoders, time
 *     if (board_loop_tick(&loop, &in, &code)) board_exit(code);   // an accepted OP_TEST_END
 *
 * board_loop_tick: link_rx of the board's bytes (unless the caller fed the link itself, as the
 * STM32's HIL router does), the tick's requests (or the caller's own commands, for a main
 * without a link peer: the runner's operator script), app_step, the servo pulse, the HIL reply
 * (HIL mode), link_tx + drain, the persisted replay floor. Without a link (loop.ls == NULL) the
 * link and replay steps are skipped.
 */

/* The parts a main owns (static storage: too large for an MCU stack). */
typedef struct {
    app_state_t *app;
    const app_params_t *ap;
    link_state_t *ls; /* NULL: no link (the runner) */
    const link_params_t *lp;
    replay_store_params_t replay_params;
    replay_storage_t replay_io;
    replay_store_state_t replay;
    bool has_replay;         /* a replay region to persist the floor in */
    uint32_t replay_pending; /* senders whose window is still to be noted (bit per sender) */
    app_out_t out;           /* the last tick's output (telemetry, acks) */
    uint8_t rxbuf[LINK_RX_BUF];
} board_loop_t;

/* What the tick runs on. */
typedef struct {
    uint32_t tick;         /* monotonic tick count (the first tick after init is 1) */
    uint32_t missed_ticks; /* board_wait_tick()'s return */
    uint16_t enc_raw_counts[BOARD_ENC_COUNT];
    bool time_given;       /* time_us is this tick's board time (HIL: from the tick count); */
    uint64_t time_us;      /* else board_get_time_us() when link_tx runs */
    bool link_fed;         /* the caller already gave this tick's bytes to link_rx */
    const app_cmd_t *cmds; /* non-NULL: these commands instead of the link's */
    uint16_t n_cmds;
    bool hil_reply; /* HIL mode: answer with a hil_actuator_t of hil_tick */
    int64_t hil_tick;
} board_tick_in_t;

/* Boot: link_init, then (with a replay region) each sender's stored floor becomes its window
 * before the first frame is decoded, and the boot counter is advanced and written
 * (replay_store_boot) and becomes the link's boot id. `ls`/`lp` may be NULL (no link), then
 * `replay_io` is ignored. Returns replay_store_init()'s result, else the boot record's
 * storage error (0 without a region: boot id 1). */
int board_loop_init(board_loop_t *l, app_state_t *app, const app_params_t *ap, link_state_t *ls,
                    const link_params_t *lp, const replay_storage_t *replay_io);

/* Waits for the tick and samples it from the board: missed periods, tick count, encoders. */
void board_tick_sample(board_tick_in_t *in);

/* The core's float pulse width to the board's integer ns, rounded; anything not a plausible
 * pulse (NaN included: every comparison fails) becomes 0, which the board clamps to its
 * minimum. The core's safety machine, not this glue, decides when the servo goes neutral. */
uint32_t board_pulse_us_to_ns(float pulse_us);

/* Hands queued link bytes to the board (never blocks: what does not fit stays in the outbox).
 * Returns the bytes still queued. */
size_t board_loop_drain(board_loop_t *l);

/* One tick (above). Returns 1 with *exit_code when an accepted OP_TEST_END asks to end the
 * run (its ack is queued; drain before exiting), else 0. */
int board_loop_tick(board_loop_t *l, const board_tick_in_t *in, int *exit_code);

#endif
