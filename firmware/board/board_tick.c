/* board_tick.c: the shared tick loop of the firmware mains (board_tick.h). */
#include "board_tick.h"

#include <assert.h>
#include <string.h>

static_assert(REPLAY_STORE_SENDERS == PROTO_SENDERS + 1u && REPLAY_STORE_BOOT_SENDER == PROTO_SENDERS &&
                  REPLAY_STORE_SENDER_SHIFT == PROTO_SENDER_SHIFT,
              "the replay store keeps the link's windows and, under the one id no frame uses, the boot counter");
static_assert((int)ENC_PLUNGE == (int)BOARD_ENC_PLUNGE && (int)ENC_PITCH == (int)BOARD_ENC_PITCH &&
                  (int)ENC_COUNT == (int)BOARD_ENC_COUNT,
              "core and board encoder orders agree");

int board_loop_init(board_loop_t *l, app_state_t *app, const app_params_t *ap, link_state_t *ls,
                    const link_params_t *lp, const replay_storage_t *replay_io)
{
    memset(l, 0, sizeof *l);
    l->app = app;
    l->ap = ap;
    l->ls = ls;
    l->lp = lp;
    if (ls == NULL) return 0;
    link_init(ls);
    if (replay_io == NULL) return 0;
    l->has_replay = true;
    l->replay_params.persist_step = REPLAY_STORE_STEP_DEFAULT;
    l->replay_io = *replay_io;
    uint64_t floor = 0u;
    int rc = replay_store_init(&l->replay, &l->replay_params, &l->replay_io, &floor); /* counted, never fatal */
    for (uint32_t i = 0; i < PROTO_SENDERS; i++) link_set_replay_floor(ls, l->replay.floors[i]);
    link_set_boot_id(ls, replay_store_boot(&l->replay, &l->replay_io)); /* a failed write is counted */
    return rc != 0 ? rc : l->replay.last_error;
}

void board_tick_sample(board_tick_in_t *in)
{
    memset(in, 0, sizeof *in);
    in->missed_ticks = board_wait_tick();
    in->tick = board_get_tick_count();
    board_read_encoder_counts(in->enc_raw_counts);
}

uint32_t board_pulse_us_to_ns(float pulse_us)
{
    if (!(pulse_us > 0.0f && pulse_us < 4.0e6f)) return 0u;
    return (uint32_t)(pulse_us * 1000.0f + 0.5f);
}

size_t board_loop_drain(board_loop_t *l)
{
    const uint8_t *tx;
    size_t pending = link_tx_peek(l->ls, &tx);
    if (pending != 0u) {
        link_tx_consume(l->ls, board_write_link_bytes(tx, pending));
        pending = link_tx_peek(l->ls, &tx);
    }
    return pending;
}

int board_loop_tick(board_loop_t *l, const board_tick_in_t *in, int *exit_code)
{
    app_in_t ain;
    memset(&ain, 0, sizeof ain);
    ain.tick = in->tick;
    ain.missed_ticks = in->missed_ticks;
    memcpy(ain.enc_raw_counts, in->enc_raw_counts, sizeof ain.enc_raw_counts);
    if (l->ls != NULL) {
        if (!in->link_fed) {
            size_t n = board_read_link_bytes(l->rxbuf, link_rx_space(l->ls));
            (void)link_rx(l->ls, l->lp, l->app, l->rxbuf, n);
        }
        link_fill_in(l->ls, &ain);
        /* after the link took the tick's frames, before app_step runs them: `armed` is the mode
         * the tick started in, so the frame that arms is persisted while still disarmed, and
         * nothing is erased or programmed while armed (replay_store.h) */
        if (l->has_replay) {
            /* the senders whose window moved, and those whose record waits for a disarm */
            l->replay_pending |= link_take_replay_advanced(l->ls);
            const uint64_t *w = link_replay_windows(l->ls);
            for (uint32_t m = l->replay_pending, i = 0; m != 0u; m >>= 1, i++) {
                if (!(m & 1u)) continue;
                (void)replay_store_note(&l->replay, &l->replay_params, &l->replay_io, w[i],
                                        l->app->safety.mode != SAFETY_DISARMED);
                if (!l->replay.deferring) l->replay_pending &= ~(1u << i);
            }
        }
    }
    if (in->cmds != NULL) {
        ain.cmds = in->cmds;
        ain.n_cmds = in->n_cmds;
    }
    (void)app_step(l->app, l->ap, &ain, &l->out);
    (void)board_write_servo_pulse_ns(board_pulse_us_to_ns(l->out.pulse_us));
    if (l->ls == NULL) return 0;
    if (in->hil_reply && link_tx_hil_actuator(l->ls, l->lp, in->hil_tick, l->out.pulse_us) != 0) {
        board_fatal("hil reply: outbox full");
    }
    link_tx(l->ls, l->lp, l->app, l->ap, &l->out, in->tick, in->time_given ? in->time_us : board_get_time_us());
    (void)board_loop_drain(l);
    return link_test_end(l->ls, exit_code) ? 1 : 0;
}
