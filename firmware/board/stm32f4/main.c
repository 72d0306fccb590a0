/* main.c: the STM32F4 firmware: init the board, then one app_step() per tick with the link glue of link.h; board glue only, no control decisions here. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board_rig.h"
#include "board_stm32f4.h"
#include "board_tick.h"
#include "board_storage.h"
#include "link.h"
#include "proto_crc.h"
#include "replay_store.h"
#include "rig_config.h" /* build/gen: app_rig_config from the rig model file (aeroctl.rigcodegen) */

/*
 * Two tick sources, one link (USART1; USART2 stays off):
 * - encoder mode (hardware): SysTick paces the tick; commands, acks, status and telemetry
 *   share the link.
 * - HIL mode (chosen when running in an emulator, where no quadrature decoder or PWM pin
 *   exists): each hil_sensor_t from the plant server (hostsim/server) is one tick; it is
 *   answered with a hil_actuator_t carrying the servo pulse, then the tick's acks and
 *   telemetry follow on the same link, multiplexed by channel. The plant server is then the
 *   only peer: it also carries the operator's signed frames (injected before the sensor frame
 *   of the tick they belong to) and hands every downlink frame to the ground-station side.
 *   Telemetry decimation is HIL_TELEMETRY_DECIMATION (bytes on the link are host time).
 *   The glue routes whole frames: sensor frames pace the tick, all others go to the link in
 *   stream order (run_hil below says why).
 *
 * Link key: a record in flash sector 11 (key_record_t below, linker symbol _key_record). An
 * erased or corrupt record leaves the key invalid: every signed frame is refused.
 *
 * Replay floor: flash sector 3 holds an append-only log of each sender's last accepted counter
 * (firmware/core/replay_store.h, a record every 5 s of signing counter; the sector is erased
 * only while disarmed). It is loaded into the link before the first frame is decoded, so a
 * signed frame recorded before a reset is refused after it. The same log keeps the boot
 * counter, advanced at every boot: the boot id a heartbeat must echo before the link takes its
 * time (firmware/core/link.h). In emulation the region is RAM (every boot is boot 1).
 */

#define HIL_TELEMETRY_DECIMATION 10u
#define KEY_RECORD_MAGIC         0x3159454Bu /* "KEY1" little-endian */

/* The flash key record; little-endian, 44 bytes; crc32c = proto_crc32c(0, bytes 0..39). */
typedef struct {
    uint32_t magic;
    uint32_t key_bytes; /* PROTO_KEY_BYTES */
    uint8_t key[PROTO_KEY_BYTES];
    uint32_t crc32c;
} key_record_t;
static_assert(sizeof(key_record_t) == 8u + PROTO_KEY_BYTES + 4u, "key record has no padding");

extern const key_record_t _key_record; /* stm32f405.ld: start of flash sector 11 */

/* 1 and the key copied out when the record is intact, else 0 (key left zero). */
static uint8_t load_key(uint8_t key[PROTO_KEY_BYTES])
{
    key_record_t rec;
    memcpy(&rec, &_key_record, sizeof rec);
    uint32_t crc = proto_crc32c(0u, (const uint8_t *)&rec, offsetof(key_record_t, crc32c));
    if (rec.magic != KEY_RECORD_MAGIC || rec.key_bytes != PROTO_KEY_BYTES || crc != rec.crc32c) {
        memset(key, 0, PROTO_KEY_BYTES);
        return 0u;
    }
    memcpy(key, rec.key, PROTO_KEY_BYTES);
    return 1u;
}

/* An accepted OP_TEST_END ends the run once its ack has left (board_exit also flushes the tx
 * ring, polled). */
_Noreturn static void test_end(board_loop_t *loop, int code)
{
    while (board_loop_drain(loop) != 0u) {}
    board_exit(code);
}

/* HIL router state: the byte stream is cut into frames at the delimiter here, so sensor frames
 * never wait behind requests in the link's inbox (see "Why the glue routes frames" below). */
typedef struct {
    uint8_t frame[PROTO_WIRE_MAX]; /* wire bytes of the frame being received, delimiter last */
    size_t len;
    bool discarding;               /* an oversize frame: drop up to the next delimiter */
    uint32_t oversize, inbox_full; /* frames dropped by the router */
    proto_rx_state_t rx;           /* decodes hil_sensor_t frames only */
    proto_msg_t msg;
} hil_router_t;

/* True when a complete wire frame carries channel `id` (first COBS code byte > 1: the next
 * byte is the first decoded byte, the channel id; a code of 1 means a zero id). */
static bool frame_is_channel(const uint8_t *wire, size_t len, uint8_t id)
{
    return len >= 3u && wire[0] > 1u && wire[1] == id;
}

/* One tick: the sensor frame's counts, this tick's requests, app_step, the reply, then acks and
 * telemetry. */
static void hil_tick(board_loop_t *loop, const aeroctl_msgs_hil_sensor_t *hs)
{
    board_tick_in_t in;
    memset(&in, 0, sizeof in);
    in.tick = (uint32_t)hs->tick + 1u; /* as on every board: the first tick after init is 1 */
    in.missed_ticks = 0u;
    in.enc_raw_counts[BOARD_ENC_PLUNGE] = (uint16_t)hs->enc_raw_counts[0];
    in.enc_raw_counts[BOARD_ENC_PITCH] = (uint16_t)hs->enc_raw_counts[1];
    (void)link_rx(loop->ls, loop->lp, loop->app, NULL, 0u);
    in.link_fed = true; /* the router gave the link its frames */
    in.hil_reply = true;
    in.hil_tick = hs->tick;
    /* board time is the tick count here (SysTick is off in HIL mode), as on the host's lockstep */
    in.time_given = true;
    in.time_us = (uint64_t)in.tick * 1000000u / (uint64_t)loop->lp->tick_hz;
    int code = 0;
    if (board_loop_tick(loop, &in, &code)) {
        test_end(loop, code);
    }
}

/*
 * HIL lockstep: one app_step per hil_sensor_t, answered first with the hil_actuator_t of the
 * same tick. Why the glue routes frames: the link stops decoding its inbox for the tick once
 * a gain entry (or APP_MAX_CMDS_PER_TICK requests) is queued, and a sensor frame behind them
 * would then never be decoded: no tick, no link_tx to free the slots, a dead lock (a gain
 * upload in HIL mode stalled at tick 0 this way). So every complete frame is looked at here:
 * sensor frames are decoded by the router's own receiver and run the tick at once; every other
 * frame goes to link_rx in stream order, so the requests sent before a sensor frame belong to
 * its tick, as far as the link's per-tick limits allow (the rest follow in the next ticks).
 */
_Noreturn static void run_hil(board_loop_t *loop)
{
    link_state_t *ls = loop->ls;
    const link_params_t *lp = loop->lp;
    uint8_t *chunk = loop->rxbuf;
    static hil_router_t r;
    memset(&r, 0, sizeof r);
    proto_rx_init(&r.rx);
    const uint8_t sensor_id = proto_channel_table[PROTO_CH_HIL_SENSOR].id;
    /* Ready: the USART drops bytes until board_init enabled it, so the plant server waits for
     * this hil_actuator_t{tick = -1, neutral} before it sends tick 0. */
    if (link_tx_hil_actuator(ls, lp, -1, loop->ap->servo.pulse_neutral_us) != 0) {
        board_fatal("hil ready frame");
    }
    (void)board_loop_drain(loop);
    for (;;) {
        (void)board_loop_drain(loop); /* a full tx ring (hardware link) keeps the rest in the outbox */
        size_t n = board_read_link_bytes(chunk, 256u);
        if (n == 0u) {
            board_stm32f4_wait_link_rx();
            continue;
        }
        for (size_t i = 0; i < n; i++) {
            uint8_t byte = chunk[i];
            if (r.discarding) {
                r.discarding = byte != 0u;
                continue;
            }
            if (r.len == sizeof r.frame) {
                r.oversize++;
                r.len = 0u;
                r.discarding = byte != 0u;
                continue;
            }
            r.frame[r.len++] = byte;
            if (byte != 0u) {
                continue;
            }
            size_t len = r.len;
            r.len = 0u;
            if (frame_is_channel(r.frame, len, sensor_id)) {
                size_t used = 0u;
                if (proto_rx_step(&r.rx, &lp->proto, r.frame, len, &used, &r.msg) == 1 &&
                    r.msg.channel == PROTO_CH_HIL_SENSOR) {
                    const aeroctl_msgs_hil_sensor_t hs = r.msg.u.hil_sensor;
                    hil_tick(loop, &hs);
                }
            } else if (link_rx(ls, lp, loop->app, r.frame, len) != len) {
                r.inbox_full++; /* the operator sent far more than the link takes per tick */
            }
        }
    }
}

int main(void)
{
    /* The servo side (PWM frame, neutral, output limits) comes from the rig model file, as on
     * the host boards: the rest of BOARD_CONFIG_DEFAULT is the board's own. */
    const board_config_t base = BOARD_CONFIG_DEFAULT;
    board_config_t cfg;
    board_config_from_rig(&cfg, &base, &app_rig_config, base.tick_hz, 0.0f);
    if (board_stm32f4_detect_emulator()) {
        cfg.input_mode = BOARD_INPUT_HIL;
    }
    int rc = board_init(&cfg);
    if (rc != 0) {
        board_fatal(board_err_name((board_err_t)-rc));
    }
    /* Static storage: the app state holds matrices and scratch space too large for the stack. */
    static app_params_t params;
    static app_state_t state;
    static link_state_t ls;
    static link_params_t lp;
    static gains_storage_t storage;
    storage = board_gain_storage();
    static_assert(sizeof(app_state_t) > 0, "app state");
    static_assert(GAINS_RECORD_BYTES <= 16384u, "a whole gains record fits one 16 KiB gain sector");
    if (storage.slot_size != 16384u) {
        board_fatal("gain slot size");
    }
    /* Every physical value (encoders, servo, limits) comes from the rig model file. */
    if (app_params_from_rig(&params, &app_rig_config, (float)cfg.tick_hz, &storage) != 0) {
        board_fatal("rig parameters");
    }
    if (cfg.input_mode == BOARD_INPUT_HIL) {
        params.telemetry_decimation = HIL_TELEMETRY_DECIMATION;
    }
    /* No built-in gain set (build/gen/gains_default.h is for test images): arming is refused
     * until a set is uploaded and committed over the link, or found in storage. */
    (void)app_init(&state, &params, NULL);

    memset(&lp, 0, sizeof lp);
    lp.proto.rx_direction = PROTO_DIR_UP;
    uint8_t key[PROTO_KEY_BYTES];
    if (load_key(key)) {
        proto_params_set_key(&lp.proto, key); /* key_valid, and the HMAC key blocks precomputed */
    }
    memset(key, 0, sizeof key);
    lp.tick_hz = (float)cfg.tick_hz;
    /* encoder mode: no armed tick pays for a whole frame's checks. HIL mode (emulation) is paced
     * by the plant server, not a clock, and its lockstep gives a tick the requests sent before
     * its sensor frame: frames are checked whole there. */
    lp.rx_units = cfg.input_mode == BOARD_INPUT_HIL ? 0u : LINK_RX_UNITS_ARMED;
    /* encoder mode: one bounded piece of link work per armed tick (link.h) */
    lp.tick_jobs = cfg.input_mode != BOARD_INPUT_HIL;
    lp.status_period_ticks = cfg.input_mode == BOARD_INPUT_HIL ? 0u : cfg.tick_hz / 2u;
    /* OP_TEST_END only in the emulator (HIL mode is chosen only there), never on a rig */
    lp.emulator_ops = cfg.input_mode == BOARD_INPUT_HIL;
    memcpy(lp.fw_version, "aeroctl-f4", 10);
    memcpy(lp.rig_model_hash, app_rig_config.model_sha256, sizeof lp.rig_model_hash);
    /* The stored floors become the link's windows before the first frame; the boot id too. */
    static board_loop_t loop;
    const replay_storage_t rio = board_replay_storage();
    (void)board_loop_init(&loop, &state, &params, &ls, &lp, &rio); /* an error leaves what was read */
    if (cfg.input_mode == BOARD_INPUT_HIL) {
        run_hil(&loop);
    }
    for (;;) {
        board_tick_in_t in;
        board_tick_sample(&in);
        int code = 0;
        if (board_loop_tick(&loop, &in, &code)) {
            test_end(&loop, code);
        }
    }
}
