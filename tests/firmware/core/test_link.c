/* Link layer tests: signed frames -> app_cmd_t for every kind, acks/telemetry/status frames, forgery and replay, tx priorities. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <math.h>
#include <string.h>

#include <cmocka.h>

#include "link.h"
#include "proto_gain.h"
#include "rig_fixture.h"
#include "wire_entry.h"

static const uint8_t KEY[32] = {1,  2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13, 14, 15, 16,
                                17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};

typedef struct {
    link_params_t lp;
    link_state_t ls;
    app_params_t ap;
    app_state_t app;
    app_out_t out;
    proto_params_t gs; /* the ground station's encoder params (same key) */
    uint64_t counter;
    uint32_t tick;
} fx_t;

static fx_t fx_storage; /* too big for the stack under ASan; reset by setup */

static int setup_no_time(void **state)
{
    fx_t *f = &fx_storage;
    memset(f, 0, sizeof *f);
    f->lp.proto.rx_direction = PROTO_DIR_UP;
    f->lp.proto.key_valid = 1;
    memcpy(f->lp.proto.key, KEY, sizeof KEY);
    f->lp.tick_hz = 1000.0f;
    f->lp.status_period_ticks = 0;
    memcpy(f->lp.rig_model_hash, app_rig_config.model_sha256, sizeof f->lp.rig_model_hash);
    memcpy(f->lp.fw_version, "test", 4);
    f->gs = f->lp.proto;
    f->gs.rx_direction = PROTO_DIR_DOWN;
    f->counter = 100;
    app_params_default(&f->ap, 1000.0f, NULL);
    f->ap.telemetry_decimation = 1;
    app_init(&f->app, &f->ap, NULL);
    link_init(&f->ls);
    *state = f;
    return 0;
}

static size_t frame(fx_t *f, const proto_msg_t *msg, uint64_t counter, uint8_t *buf, size_t cap);
static int drain(fx_t *f, proto_msg_t *msgs, int max);
static void tick(fx_t *f);

static proto_msg_t heartbeat_msg(int32_t seq, uint32_t boot_id)
{
    proto_msg_t hb;
    memset(&hb, 0, sizeof hb);
    hb.channel = PROTO_CH_GS_HEARTBEAT;
    hb.u.gs_heartbeat.seq = seq;
    hb.u.gs_heartbeat.boot_id = (int32_t)boot_id;
    return hb;
}

/* A heartbeat echoing the boot id, signed at `counter`: what gives the firmware its time. */
static void send_heartbeat_at(fx_t *f, uint64_t counter, uint32_t boot_id)
{
    static uint8_t buf[PROTO_WIRE_MAX];
    proto_msg_t hb = heartbeat_msg(1, boot_id);
    size_t n = frame(f, &hb, counter, buf, sizeof buf);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, buf, n), n);
}

/* The fixture as a board after boot: the bridge's first heartbeat has given it its time
 * (signing counter 100 + 1, the tools' counters follow). */
static int setup(void **state)
{
    setup_no_time(state);
    fx_t *f = *state;
    send_heartbeat_at(f, ++f->counter, link_boot_id(&f->ls));
    assert_true(link_time_known(&f->ls));
    tick(f);
    proto_msg_t got[8];
    (void)drain(f, got, 8);
    (void)link_take_replay_advanced(&f->ls);
    return 0;
}

/* Encode msg as the ground station would; returns the wire length. */
static size_t frame(fx_t *f, const proto_msg_t *msg, uint64_t counter, uint8_t *buf, size_t cap)
{
    int n = proto_encode_frame(&f->gs, msg, counter, buf, cap);
    assert_true(n > 0);
    return (size_t)n;
}

static void send_msg(fx_t *f, const proto_msg_t *msg)
{
    static uint8_t buf[PROTO_WIRE_MAX];
    size_t n = frame(f, msg, ++f->counter, buf, sizeof buf);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, buf, n), n);
}

static proto_msg_t cmd_msg(int8_t op, int32_t seq)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_COMMAND;
    m.u.command.op = op;
    m.u.command.seq = seq;
    /* as the ground station sends them: naming the rig the set was designed for, this board's */
    memcpy(m.u.command.expect_rig_model_hash, app_rig_config.model_sha256, sizeof m.u.command.expect_rig_model_hash);
    return m;
}

/* One tick: app_step on the link's commands, then link_tx. */
static void tick(fx_t *f)
{
    app_in_t in;
    memset(&in, 0, sizeof in);
    in.tick = ++f->tick;
    link_fill_in(&f->ls, &in);
    assert_int_equal(app_step(&f->app, &f->ap, &in, &f->out), 0);
    link_tx(&f->ls, &f->lp, &f->app, &f->ap, &f->out, in.tick, (uint64_t)in.tick * 1000u);
}

static int sum_rx_errors_zero(const proto_rx_state_t *rx)
{
    for (int k = 0; k < PROTO_ERR_COUNT; k++)
        if (rx->counters.err[k]) return 0;
    return 1;
}

/* Decode everything in the outbox as the ground station, after finishing the downlink tags
 * still pending (the ticks a board would spend on them); returns the message count. */
static int drain(fx_t *f, proto_msg_t *msgs, int max)
{
    static proto_rx_state_t rx;
    proto_rx_init(&rx);
    (void)link_tx_tag(&f->ls, UINT32_MAX);
    assert_int_equal(link_tx_tags_pending(&f->ls), 0);
    const uint8_t *b;
    size_t n = link_tx_peek(&f->ls, &b);
    int k = 0;
    size_t used;
    while (n && k < max && proto_rx_step(&rx, &f->gs, b, n, &used, &msgs[k]) == 1) {
        b += used;
        n -= used;
        k++;
    }
    assert_int_equal(sum_rx_errors_zero(&rx), 1);
    link_tx_consume(&f->ls, link_tx_peek(&f->ls, &b));
    return k;
}

static int tag_is_valid(const proto_msg_t *got);

/* The first ack among what drain() returns (acks reach the outbox after the tick's telemetry). */
static proto_msg_t drain_ack(fx_t *f)
{
    static proto_msg_t got[16];
    int k = drain(f, got, 16);
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK) return got[j];
    fail_msg("no ack among %d frames", k);
    return got[0];
}

/* Finish the pending downlink tags (what the next ticks' link_tx would do). */
static void finish_tags(fx_t *f)
{
    (void)link_tx_tag(&f->ls, UINT32_MAX);
    assert_int_equal(link_tx_tags_pending(&f->ls), 0);
}

static void test_every_command_op_becomes_its_app_cmd(void **state)
{
    fx_t *f = *state;
    struct {
        int8_t op;
        app_cmd_kind_t kind;
    } map[] = {
        {AEROCTL_MSGS_COMMAND_T_OP_ARM, APP_CMD_ARM},
        {AEROCTL_MSGS_COMMAND_T_OP_DISARM, APP_CMD_DISARM},
        {AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, APP_CMD_SET_AIRSPEED},
        {AEROCTL_MSGS_COMMAND_T_OP_EXCITE_START, APP_CMD_EXC_START},
        {AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, APP_CMD_EXC_STOP},
        {AEROCTL_MSGS_COMMAND_T_OP_SET_DECIMATION, APP_CMD_SET_DECIMATION},
        {AEROCTL_MSGS_COMMAND_T_OP_SAVE_GAINS, APP_CMD_SAVE_GAINS},
        {AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, APP_CMD_COMMIT_GAINS},
        {AEROCTL_MSGS_COMMAND_T_OP_ARM_ON_RELEASE, APP_CMD_ARM_ON_RELEASE},
        {AEROCTL_MSGS_COMMAND_T_OP_RESET, APP_CMD_RESET},
    };
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++) {
        proto_msg_t m = cmd_msg(map[i].op, (int32_t)(10 + i));
        m.u.command.airspeed_m_s = 17.5f;
        m.u.command.telemetry_decimation = 25;
        m.u.command.excite_kind = AEROCTL_MSGS_COMMAND_T_EXCITE_CHIRP;
        m.u.command.excite_amplitude_rad = 0.05f;
        m.u.command.excite_f0_hz = 1.0f;
        m.u.command.excite_f1_hz = 9.0f;
        m.u.command.excite_duration_s = 2.0f;
        send_msg(f, &m);
        app_in_t in = {0};
        link_fill_in(&f->ls, &in);
        assert_int_equal(in.n_cmds, 1);
        assert_int_equal(in.cmds[0].kind, map[i].kind);
        assert_int_equal(in.cmds[0].seq, 10 + i);
        if (map[i].kind == APP_CMD_SET_AIRSPEED) assert_true(in.cmds[0].arg.airspeed_m_s == 17.5f);
        if (map[i].kind == APP_CMD_SET_DECIMATION) assert_int_equal(in.cmds[0].arg.decimation, 25);
        if (map[i].kind == APP_CMD_EXC_START) {
            assert_int_equal(in.cmds[0].arg.exc.kind, EXC_CHIRP);
            assert_int_equal(in.cmds[0].arg.exc.duration_ticks, 2000);
            assert_true(in.cmds[0].arg.exc.f1_hz == 9.0f && in.cmds[0].arg.exc.amplitude_rad == 0.05f);
        }
        tick(f);
        proto_msg_t got[4];
        int k = drain(f, got, 4);
        int acks = 0;
        for (int j = 0; j < k; j++) {
            if (got[j].channel != PROTO_CH_ACK) continue;
            acks++;
            assert_int_equal(got[j].u.ack.seq, 10 + i);
            assert_int_equal(got[j].u.ack.request_op, map[i].op);
            assert_int_equal(got[j].u.ack.request_channel, 16);
            assert_int_equal(got[j].u.ack.result, link_ack_result(&f->out.acks[0]));
        }
        assert_int_equal(acks, 1);
    }
}

/* EXCITE_PRBS: the bit rate f0 becomes whole ticks per bit with the link's fixed seed; a rate
 * that is not positive and finite, or above the tick rate, becomes 0 ticks (exc_start refuses). */
static void test_prbs_excitation_from_the_wire(void **state)
{
    fx_t *f = *state;
    const float rates[] = {20.0f, 1000.0f, 3.0f, 0.0f, -5.0f, NAN, INFINITY, 1500.0f};
    const uint16_t want[] = {50, 1, 333, 0, 0, 0, 0, 0};
    for (size_t i = 0; i < sizeof rates / sizeof rates[0]; i++) {
        proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_START, (int32_t)(900 + i));
        m.u.command.excite_kind = AEROCTL_MSGS_COMMAND_T_EXCITE_PRBS;
        m.u.command.excite_amplitude_rad = 0.02f;
        m.u.command.excite_f0_hz = rates[i];
        m.u.command.excite_f1_hz = 7.0f;
        m.u.command.excite_duration_s = 1.0f;
        send_msg(f, &m);
        app_in_t in = {0};
        link_fill_in(&f->ls, &in);
        assert_int_equal(in.n_cmds, 1);
        const exc_config_t *e = &in.cmds[0].arg.exc;
        assert_int_equal(e->kind, EXC_PRBS);
        assert_int_equal(e->prbs_bit_ticks, want[i]);
        assert_int_equal(e->prbs_seed, LINK_PRBS_SEED);
        assert_int_equal(e->duration_ticks, 1000);
        assert_true(e->amplitude_rad == 0.02f && e->f0_hz == 0.0f && e->f1_hz == 0.0f);
        tick(f);
        proto_msg_t got[4];
        (void)drain(f, got, 4);
    }
}

static void test_heartbeat_becomes_app_heartbeat_and_is_not_acked(void **state)
{
    fx_t *f = *state;
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GS_HEARTBEAT;
    m.u.gs_heartbeat.seq = 7;
    send_msg(f, &m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    assert_int_equal(in.cmds[0].kind, APP_CMD_HEARTBEAT);
    tick(f);
    proto_msg_t got[4];
    int k = drain(f, got, 4);
    for (int j = 0; j < k; j++) assert_int_not_equal(got[j].channel, PROTO_CH_ACK);
}

static void test_arm_with_wrong_expected_hash_is_nacked_by_the_link(void **state)
{
    fx_t *f = *state;
    const int8_t ops[] = {AEROCTL_MSGS_COMMAND_T_OP_ARM, AEROCTL_MSGS_COMMAND_T_OP_ARM_ON_RELEASE};
    for (unsigned i = 0; i < 2; i++) {
        proto_msg_t m = cmd_msg(ops[i], (int32_t)(5 + i));
        m.u.command.expect_gain_set_hash[0] = 0xAB; /* the app holds no set: hash is all zero */
        send_msg(f, &m);
        app_in_t in = {0};
        link_fill_in(&f->ls, &in);
        assert_int_equal(in.n_cmds, 0);
        tick(f);
        proto_msg_t a = drain_ack(f);
        assert_int_equal(a.u.ack.result, AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH);
        assert_int_equal(link_counters(&f->ls)->refused_by_link, i + 1);
    }
}

/* A refused arm's ack carries the refusal and, for a limit, the measured values and threshold. */
static void test_refused_arm_ack_carries_the_refusal_and_the_measured_values(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 8); /* no gains: hash all zero matches */
    send_msg(f, &m);
    tick(f);
    proto_msg_t got[4];
    int k = drain(f, got, 4);
    int acks = 0;
    for (int j = 0; j < k; j++) {
        if (got[j].channel != PROTO_CH_ACK) continue;
        acks++;
        assert_int_equal(got[j].u.ack.result, AEROCTL_MSGS_ACK_T_NACK_NO_GAINS);
        assert_int_equal(got[j].u.ack.refusal, AEROCTL_MSGS_ACK_T_REFUSE_NO_GAINS);
        assert_true(got[j].u.ack.limit_value == 0.0f);
        /* the error bits of this very tick (not of the last telemetry frame) */
        assert_true(got[j].u.ack.error_bits & (1 << AEROCTL_MSGS_STATUS_T_ERRBIT_NO_GAINS));
    }
    assert_int_equal(acks, 1);
}

static void test_arm_for_another_rig_model_is_nacked_and_status_names_the_rig(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 6);
    memcpy(m.u.command.expect_rig_model_hash, app_rig_config.model_sha256, 32);
    m.u.command.expect_rig_model_hash[31] ^= 1u; /* one bit off the board's rig model */
    send_msg(f, &m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 0); /* never reaches the app */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 7);
    send_msg(f, &m);
    tick(f);
    proto_msg_t got[6];
    int k = drain(f, got, 6);
    int acks = 0, status = 0;
    for (int j = 0; j < k; j++) {
        if (got[j].channel == PROTO_CH_ACK && got[j].u.ack.seq == 6) {
            assert_int_equal(got[j].u.ack.result, AEROCTL_MSGS_ACK_T_NACK_RIG_MISMATCH);
            acks++;
        }
        if (got[j].channel == PROTO_CH_STATUS) {
            assert_memory_equal(got[j].u.status.rig_model_hash, app_rig_config.model_sha256, 32);
            status++;
        }
    }
    assert_int_equal(acks, 1);
    assert_int_equal(status, 1);
    assert_true(app_rig_config.model_sha256[0] | app_rig_config.model_sha256[1]); /* a real hash */
}

static void test_status_request_test_end_and_select_entry(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 1);
    send_msg(f, &m);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_ENTRY, 2);
    send_msg(f, &m);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_TEST_END, 3);
    m.u.command.entry_index = 4;
    f->lp.emulator_ops = true; /* the host build's and the emulated STM32's setting */
    send_msg(f, &m);
    int code = -1;
    assert_false(link_test_end(&f->ls, &code)); /* not before its ack is queued */
    tick(f);
    /* the ending tick finishes its tags at once (a lockstep board gets no later tick) */
    assert_int_equal(link_tx_tags_pending(&f->ls), 0);
    assert_true(link_test_end(&f->ls, &code));
    assert_int_equal(code, 4);
    proto_msg_t got[8];
    int k = drain(f, got, 8);
    int acks = 0, status = 0;
    for (int j = 0; j < k; j++) {
        if (got[j].channel == PROTO_CH_ACK) {
            acks++;
            if (got[j].u.ack.seq == 2)
                assert_int_equal(got[j].u.ack.result, AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP);
            else
                assert_int_equal(got[j].u.ack.result, AEROCTL_MSGS_ACK_T_RESULT_OK);
        }
        if (got[j].channel == PROTO_CH_STATUS) {
            status++;
            assert_int_equal(got[j].u.status.protocol_version, PROTO_VERSION);
            assert_memory_equal(got[j].u.status.fw_version, "test", 4);
            assert_int_equal(got[j].u.status.safety_state, AEROCTL_MSGS_STATUS_T_STATE_DISARMED);
        }
    }
    assert_int_equal(acks, 3);
    assert_int_equal(status, 1);
}

/* A 2-state stable entry (Phi - L C and Phi - Gamma K Schur) on the wire. */
static void wire_entry(aeroctl_msgs_gain_entry_t *e, int16_t index, int16_t count, float lo, float hi)
{
    wire_entry_fill(e, "unit", 0x5A, index, count, lo, hi, 1000.0f);
    e->seq = 40 + index;
    proto_gain_entry_digest(e, e->digest);
}

/* A gain-entry message holding wire_entry(index, count) for 10..20 m/s. */
static proto_msg_t entry_msg(int16_t index, int16_t count)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GAIN_ENTRY;
    wire_entry(&m.u.gain_entry, index, count, 10.0f, 20.0f);
    return m;
}

static void test_gain_entry_while_not_disarmed_is_refused_before_any_validation(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = entry_msg(0, 2);
    m.u.gain_entry.K[0] = 99.0f;       /* digest no longer matches: a validating path would say so */
    f->app.safety.mode = SAFETY_ARMED; /* the link reads only the mode */
    send_msg(f, &m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 0);
    f->app.safety.mode = SAFETY_DISARMED;
    tick(f);
    assert_int_equal(drain_ack(f).u.ack.result, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
}

/* Armed: an entry signed with the wrong key, in 200-byte pieces as the 2 Mbaud link delivers
 * it per tick, is answered NACK_BAD_STATE with its seq and never authenticated (no auth error,
 * the replay counter stays); the command after it in the stream is decoded as usual. The NACK
 * is not remembered: once disarmed, a valid entry with that seq is executed, not answered
 * from memory. */
static void test_gain_entry_while_armed_is_cut_before_authentication(void **state)
{
    fx_t *f = *state;
    static uint8_t wire[2 * PROTO_WIRE_MAX];
    proto_msg_t m = entry_msg(0, 1);
    m.u.gain_entry.seq = 4242;
    proto_params_t forger = f->gs;
    forger.key[0] ^= 0xffu;
    int n1 = proto_encode_frame(&forger, &m, ++f->counter, wire, PROTO_WIRE_MAX);
    assert_true(n1 > 1000);
    proto_msg_t c = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 77);
    size_t n = (size_t)n1 + frame(f, &c, ++f->counter, wire + n1, PROTO_WIRE_MAX);
    f->app.safety.mode = SAFETY_ARMED; /* the link reads only the mode */
    int nacks = 0, others = 0;
    for (size_t pos = 0; pos < n; pos += 200) {
        size_t take = n - pos < 200 ? n - pos : 200;
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, wire + pos, take), take);
        app_in_t in = {0};
        link_fill_in(&f->ls, &in);
        for (uint16_t i = 0; i < in.n_cmds; i++) assert_int_not_equal(in.cmds[i].kind, APP_CMD_UPLOAD_ENTRY);
        tick(f);
        proto_msg_t got[4];
        int k = drain(f, got, 4);
        for (int i = 0; i < k; i++) {
            if (got[i].channel != PROTO_CH_ACK) continue;
            if (got[i].u.ack.request_channel == proto_channel_table[PROTO_CH_GAIN_ENTRY].id) {
                assert_int_equal(got[i].u.ack.seq, 4242);
                assert_int_equal(got[i].u.ack.result, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
                /* tagged, but bound to no request: the frame's counter was never read */
                assert_true(tag_is_valid(&got[i]));
                assert_true(got[i].u.ack.request_counter == 0);
                nacks++;
            } else {
                assert_int_equal(got[i].u.ack.seq, 77);
                others++;
            }
        }
    }
    assert_int_equal(nacks, 1);
    assert_int_equal(others, 1);
    assert_int_equal(sum_rx_errors_zero(&f->ls.rx), 1);
    assert_int_equal(link_counters(&f->ls)->entries_cut_refused, 1);
    assert_int_equal(link_replay_counter(&f->ls), f->counter); /* the command's counter */

    f->app.safety.mode = SAFETY_DISARMED;
    m = entry_msg(0, 1);
    m.u.gain_entry.seq = 4242;
    send_msg(f, &m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    assert_int_equal(in.cmds[0].kind, APP_CMD_UPLOAD_ENTRY);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 0);
}

/* An entry whose head came while disarmed and whose rest comes once armed is cut too (never
 * verified in an armed tick), and so is an entry right behind an ARM of the same tick. A cut
 * frame that is not a gain_entry_t (wrong fingerprint) is dropped without an answer. */
static void test_gain_entry_cut_when_armed_mid_frame_or_behind_an_arm(void **state)
{
    fx_t *f = *state;
    static uint8_t wire[PROTO_WIRE_MAX];
    proto_msg_t m = entry_msg(0, 1);
    size_t n = frame(f, &m, ++f->counter, wire, sizeof wire);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, wire, 40), 40);
    f->app.safety.mode = SAFETY_ARMED;
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, wire + 40, n - 40), n - 40);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 0);
    assert_int_equal(link_counters(&f->ls)->entries_cut_refused, 1);
    f->app.safety.mode = SAFETY_DISARMED;
    tick(f);
    proto_msg_t got[4];
    assert_int_equal(drain_ack(f).u.ack.result, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);

    /* ARM then an entry in one tick's bytes: the entry is cut (the ARM is refused by the app
     * here, no gain set: what matters is that the entry was never validated) */
    static uint8_t two[2 * PROTO_WIRE_MAX];
    proto_msg_t arm = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 5);
    size_t k = frame(f, &arm, ++f->counter, two, PROTO_WIRE_MAX);
    k += frame(f, &m, ++f->counter, two + k, PROTO_WIRE_MAX);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, two, k), k);
    memset(&in, 0, sizeof in);
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    assert_int_equal(in.cmds[0].kind, APP_CMD_ARM);
    assert_int_equal(link_counters(&f->ls)->entries_cut_refused, 2);
    tick(f);
    (void)drain(f, got, 4);

    /* a gain-entry id with another type's bytes behind it: dropped, no ack */
    f->app.safety.mode = SAFETY_ARMED;
    const uint8_t junk[] = {0x17, 0x11, 1,  2,  3,  4,  5,  6,  7,  8,  9,  10,
                            11,   12,   13, 14, 15, 16, 17, 18, 19, 20, 21, 0x00};
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, junk, sizeof junk), sizeof junk);
    assert_int_equal(link_counters(&f->ls)->entries_cut_dropped, 1);
    tick(f);
    int left = drain(f, got, 4);
    for (int i = 0; i < left; i++) assert_int_not_equal(got[i].channel, PROTO_CH_ACK);
}

/* rx_units bounds link_rx's work per call while armed: a command arriving whole in one call
 * is decoded over several calls (its CRC and HMAC in slices), then exactly as unbounded; the
 * same command while disarmed is decoded in the call it arrives in. */
static void test_armed_rx_work_per_call_is_bounded_and_the_command_still_arrives(void **state)
{
    fx_t *f = *state;
    f->lp.rx_units = LINK_RX_UNITS_ARMED;
    proto_params_set_key(&f->lp.proto, KEY);
    proto_msg_t c = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 31);
    send_msg(f, &c); /* disarmed: at once */
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    tick(f);
    f->app.safety.mode = SAFETY_ARMED;
    c = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 32);
    send_msg(f, &c);
    int calls = 1;
    for (;;) {
        memset(&in, 0, sizeof in);
        link_fill_in(&f->ls, &in);
        if (in.n_cmds != 0) break;
        assert_true(calls < 100);
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
        calls++;
    }
    assert_int_equal(in.cmds[0].kind, APP_CMD_EXC_STOP);
    assert_int_equal(in.cmds[0].seq, 32);
    /* 133 bytes, 3 + 1 blocks of 64 rounds: > 300 units, so > 300 / LINK_RX_UNITS_ARMED calls */
    assert_true(calls > 300 / (int)LINK_RX_UNITS_ARMED);
    assert_int_equal(sum_rx_errors_zero(&f->ls.rx), 1);
}

/* Upload a 1-entry set with the given hash byte (entry 10..30 m/s), not committed. */
static void stage_set(fx_t *f, uint8_t hash_byte, int32_t seq)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GAIN_ENTRY;
    wire_entry(&m.u.gain_entry, 0, 1, 10.0f, 30.0f);
    memset(m.u.gain_entry.set_hash, hash_byte, sizeof m.u.gain_entry.set_hash);
    m.u.gain_entry.seq = seq;
    proto_gain_entry_digest(&m.u.gain_entry, m.u.gain_entry.digest);
    send_msg(f, &m);
    tick(f);
    proto_msg_t got[4];
    assert_true(drain(f, got, 4) >= 1);
    assert_int_equal(got[0].u.ack.result, AEROCTL_MSGS_ACK_T_RESULT_OK);
}

static int8_t ack_result_of(const proto_msg_t *got, int k, int32_t seq)
{
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK && got[j].u.ack.seq == seq) return got[j].u.ack.result;
    fail_msg("no ack for seq %d", (int)seq);
    return 0;
}

/* ARM(set A) and COMMIT(staged set B) in one tick were both acked and the rig
 * armed on B (the link checked ARM's hash at decode, the app ran the COMMIT first). */
static void test_arm_and_a_commit_of_another_set_in_one_tick_never_arm_on_the_other_set(void **state)
{
    fx_t *f = *state;
    for (int order = 0; order < 2; order++) {
        setup(state);
        stage_set(f, 0x5A, 70);
        proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 71);
        send_msg(f, &m);
        m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, 72);
        m.u.command.airspeed_m_s = 15.0f;
        send_msg(f, &m);
        tick(f);
        proto_msg_t got[8];
        drain(f, got, 8);
        for (int k = 0; k < 200; k++) tick(f); /* encoders healthy */
        drain(f, got, 8);
        stage_set(f, 0x5B, 73); /* set B staged, A active */
        proto_msg_t arm = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 74);
        memset(arm.u.command.expect_gain_set_hash, 0x5A, 32);
        proto_msg_t commit = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 75);
        send_msg(f, order ? &commit : &arm);
        send_msg(f, order ? &arm : &commit);
        tick(f);
        int k = drain(f, got, 8);
        assert_int_equal(ack_result_of(got, k, 75), AEROCTL_MSGS_ACK_T_RESULT_OK);
        /* either order: the link saw A active at decode, the app refuses at the point of arming */
        assert_int_equal(ack_result_of(got, k, 74), AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH);
        assert_int_equal(f->app.safety.mode, SAFETY_DISARMED);
        assert_int_equal(gains_active(&f->app.gains)->hash[0], 0x5B);
        /* ARM naming B now arms */
        memset(arm.u.command.expect_gain_set_hash, 0x5B, 32);
        arm.u.command.seq = 76;
        send_msg(f, &arm);
        tick(f);
        k = drain(f, got, 8);
        assert_int_equal(ack_result_of(got, k, 76), AEROCTL_MSGS_ACK_T_RESULT_OK);
        assert_int_equal(f->app.safety.mode, SAFETY_ARMED);
    }
}

/* OP_TEST_END ended the program while armed, and on a rig build. */
static void test_test_end_is_refused_on_a_rig_build_and_while_armed(void **state)
{
    fx_t *f = *state;
    int code = -1;
    proto_msg_t got[8];
    /* a rig build (emulator_ops false): unknown op */
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_TEST_END, 80);
    send_msg(f, &m);
    tick(f);
    assert_false(link_test_end(&f->ls, &code));
    int k = drain(f, got, 8);
    assert_int_equal(ack_result_of(got, k, 80), AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP);
    /* emulator, armed: bad state, the program goes on */
    f->lp.emulator_ops = true;
    stage_set(f, 0x5A, 81);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 82);
    send_msg(f, &m);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, 83);
    m.u.command.airspeed_m_s = 15.0f;
    send_msg(f, &m);
    for (int j = 0; j < 200; j++) tick(f);
    drain(f, got, 8);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 84);
    memset(m.u.command.expect_gain_set_hash, 0x5A, 32);
    send_msg(f, &m);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_TEST_END, 85); /* same tick as the ARM */
    send_msg(f, &m);
    tick(f);
    k = drain(f, got, 8);
    assert_int_equal(ack_result_of(got, k, 84), AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(ack_result_of(got, k, 85), AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
    assert_false(link_test_end(&f->ls, &code));
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_TEST_END, 86); /* armed */
    send_msg(f, &m);
    tick(f);
    k = drain(f, got, 8);
    assert_int_equal(ack_result_of(got, k, 86), AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
    assert_false(link_test_end(&f->ls, &code));
    /* DISARM and TEST_END in one tick: disarmed first, then the program ends */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 87);
    send_msg(f, &m);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_TEST_END, 88);
    m.u.command.entry_index = 3;
    send_msg(f, &m);
    tick(f);
    assert_true(link_test_end(&f->ls, &code));
    assert_int_equal(code, 3);
}

static void test_gain_upload_and_commit_make_the_set_active(void **state)
{
    fx_t *f = *state;
    proto_msg_t m;
    for (int16_t i = 0; i < 2; i++) {
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GAIN_ENTRY;
        wire_entry(&m.u.gain_entry, i, 2, i ? 20.0f : 10.0f, i ? 30.0f : 20.0f);
        send_msg(f, &m);
        app_in_t in = {0};
        link_fill_in(&f->ls, &in);
        assert_int_equal(in.n_cmds, 1);
        assert_int_equal(in.cmds[0].kind, APP_CMD_UPLOAD_ENTRY);
        assert_int_equal(in.cmds[0].arg.upload.index, i);
        assert_int_equal(in.cmds[0].arg.upload.n_entries, 2);
        const gains_entry_t *e = in.cmds[0].arg.upload.entry;
        assert_int_equal(e->n_states, 2);
        assert_int_equal(e->q.x, 24);
        assert_int_equal(e->q.u, 26);
        assert_int_equal(e->Phi_q[17], (int32_t)(0.8f * 1073741824.0f + 0.5f));
        tick(f);
        proto_msg_t a = drain_ack(f);
        assert_int_equal(a.u.ack.request_channel, 17);
        assert_int_equal(a.u.ack.result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    }
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 60);
    send_msg(f, &m);
    tick(f);
    proto_msg_t a = drain_ack(f);
    assert_int_equal(a.u.ack.result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    uint8_t h[32];
    memset(h, 0x5A, sizeof h);
    assert_memory_equal(a.u.ack.active_gain_hash, h, 32);
    assert_int_equal(gains_active(&f->app.gains)->n_entries, 2);
}

static void test_gain_entry_with_bad_digest_or_sizes_is_nacked_and_counted(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = entry_msg(0, 1);
    m.u.gain_entry.K[0] = 0.75f; /* content changed after the digest */
    send_msg(f, &m);
    tick(f);
    assert_int_equal(drain_ack(f).u.ack.result, AEROCTL_MSGS_ACK_T_NACK_DIGEST_MISMATCH);
    wire_entry(&m.u.gain_entry, 0, 1, 10.0f, 20.0f);
    m.u.gain_entry.seq = 41; /* a new request (seq 40 again would be a retry of the first) */
    m.u.gain_entry.x_frac_bits = 40;
    proto_gain_entry_digest(&m.u.gain_entry, m.u.gain_entry.digest);
    send_msg(f, &m);
    tick(f);
    assert_int_equal(drain_ack(f).u.ack.result, AEROCTL_MSGS_ACK_T_NACK_INVALID_GAINS);
    assert_int_equal(link_counters(&f->ls)->refused_by_link, 2);
}

static void test_forged_and_replayed_frames_are_refused_and_counted(void **state)
{
    fx_t *f = *state;
    uint8_t buf[PROTO_WIRE_MAX];
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 1);
    proto_params_t forger = f->gs;
    forger.key[0] ^= 1;
    size_t n = (size_t)proto_encode_frame(&forger, &m, 500, buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, n);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 0);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_AUTH], 1);
    n = frame(f, &m, 600, buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, n);
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    tick(f);
    link_rx(&f->ls, &f->lp, &f->app, buf, n); /* the same frame again */
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 0);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY], 1);
    /* the counters reach telemetry */
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8);
    int last = -1; /* the newest telemetry frame (the first one is from before the replay) */
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_TELEMETRY) last = j;
    assert_true(last >= 0);
    assert_int_equal(got[last].u.telemetry.auth_failure_count, 2);
    assert_int_equal(got[last].u.telemetry.frames_dropped_count, 2);
}

static void test_full_outbox_drops_telemetry_never_acks(void **state)
{
    fx_t *f = *state;
    /* the board takes nothing: telemetry fills the outbox down to the ack reserve */
    for (int i = 0; i < 100; i++) tick(f);
    const link_counters_t *c = link_counters(&f->ls);
    assert_true(c->tlm_dropped > 0);
    const uint8_t *b;
    size_t before = link_tx_peek(&f->ls, &b);
    assert_true(LINK_TX_BUF - before >= LINK_ACK_RESERVE);
    /* a full tick of commands still gets every ack */
    for (int i = 0; i < APP_MAX_CMDS_PER_TICK; i++) {
        proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 200 + i);
        send_msg(f, &m);
    }
    uint32_t tlm_dropped = c->tlm_dropped;
    tick(f);
    finish_tags(f);
    assert_int_equal(c->acks_dropped, 0);
    assert_int_equal(c->acks_sent, APP_MAX_CMDS_PER_TICK);
    assert_int_equal(c->tlm_dropped, tlm_dropped + 1);
    static proto_msg_t got[64];
    int k = drain(f, got, 64);
    int acks = 0;
    for (int j = 0; j < k; j++) acks += got[j].channel == PROTO_CH_ACK;
    assert_int_equal(acks, APP_MAX_CMDS_PER_TICK);
    /* after draining, telemetry flows again and reports the drops */
    tick(f);
    k = drain(f, got, 64);
    assert_int_equal(k, 1);
    assert_int_equal(got[0].channel, PROTO_CH_TELEMETRY);
    assert_true((uint32_t)got[0].u.telemetry.error_bits & LINK_BIT_TX_DROPPED);
}

/* Acks of seq among the drained messages: count, and the last one in *out. */
static int acks_of(const proto_msg_t *got, int k, int32_t seq, aeroctl_msgs_ack_t *out)
{
    int c = 0;
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK && got[j].u.ack.seq == seq) {
            c++;
            if (out) *out = got[j].u.ack;
        }
    return c;
}

/* Send, tick, drain: the ack of seq (exactly one expected) and the app commands seen. */
static aeroctl_msgs_ack_t exchange(fx_t *f, const proto_msg_t *m, int32_t seq, uint16_t *n_cmds)
{
    send_msg(f, m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    *n_cmds = in.n_cmds;
    tick(f);
    static proto_msg_t got[16];
    int k = drain(f, got, 16);
    aeroctl_msgs_ack_t a;
    memset(&a, 0, sizeof a);
    assert_int_equal(acks_of(got, k, seq, &a), 1);
    return a;
}

static void install_unit_set(fx_t *f)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GAIN_ENTRY;
    wire_entry(&m.u.gain_entry, 0, 1, 10.0f, 30.0f);
    uint16_t n;
    assert_int_equal(exchange(f, &m, 40, &n).result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(n, 1);
}

/* A staged set is committed only by a commit naming this board's rig model: one naming another
 * rig (one bit off) or none (all zero) is refused by the link, the staged set stays inactive, and
 * a commit naming the board's rig then activates it. */
static void test_commit_for_another_rig_model_or_none_is_nacked_and_leaves_the_set_staged(void **state)
{
    fx_t *f = *state;
    install_unit_set(f);
    uint8_t active_before[32];
    memcpy(active_before, gains_active(&f->app.gains)->hash, sizeof active_before);
    for (int32_t seq = 61; seq <= 62; seq++) {
        proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, seq);
        if (seq == 61)
            m.u.command.expect_rig_model_hash[0] ^= 0x80u;
        else
            memset(m.u.command.expect_rig_model_hash, 0, sizeof m.u.command.expect_rig_model_hash);
        uint16_t n;
        aeroctl_msgs_ack_t a = exchange(f, &m, seq, &n);
        assert_int_equal(n, 0); /* never reaches the app */
        assert_int_equal(a.result, AEROCTL_MSGS_ACK_T_NACK_RIG_MISMATCH);
        assert_memory_equal(gains_active(&f->app.gains)->hash, active_before, 32);
        assert_memory_equal(a.active_gain_hash, active_before, 32);
    }
    assert_int_equal(link_counters(&f->ls)->refused_by_link, 2);
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 63);
    uint16_t n;
    assert_int_equal(exchange(f, &m, 63, &n).result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(n, 1);
    uint8_t h[32];
    memset(h, 0x5A, sizeof h);
    assert_memory_equal(gains_active(&f->app.gains)->hash, h, 32);
}

/* A late ack: the ground station retries with a fresh counter and the same seq. The commit is
 * not executed again (it would be NACKed: nothing staged) and the first ack comes back. */
static void test_retried_commit_gets_the_remembered_ack_and_is_not_executed_again(void **state)
{
    fx_t *f = *state;
    install_unit_set(f);
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS, 60);
    uint16_t n;
    aeroctl_msgs_ack_t first = exchange(f, &m, 60, &n);
    assert_int_equal(n, 1);
    assert_int_equal(first.result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    tick(f);
    tick(f);
    proto_msg_t scratch[8];
    drain(f, scratch, 8);
    m.u.command.utime = 12345; /* the client re-stamps a retry */
    aeroctl_msgs_ack_t again = exchange(f, &m, 60, &n);
    assert_int_equal(n, 0); /* nothing reached the app */
    assert_memory_equal(&again, &first, sizeof first);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 1);
    uint8_t h[32];
    memset(h, 0x5A, sizeof h);
    assert_memory_equal(gains_active(&f->app.gains)->hash, h, 32);
    /* a retry of the staged entry (seq 40, gain-entry channel) is remembered on its own */
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GAIN_ENTRY;
    wire_entry(&m.u.gain_entry, 0, 1, 10.0f, 30.0f);
    assert_int_equal(exchange(f, &m, 40, &n).result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(n, 0);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 2);
}

/* A retried NACK stays the same NACK; replays (same counter) are still refused, unanswered. */
static void test_retried_refusal_gets_the_same_nack_and_replays_stay_refused(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 70);
    memset(m.u.command.expect_gain_set_hash, 0x33, 32);
    uint16_t n;
    assert_int_equal(exchange(f, &m, 70, &n).result, AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH);
    uint32_t refused = link_counters(&f->ls)->refused_by_link;
    assert_int_equal(exchange(f, &m, 70, &n).result, AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH);
    assert_int_equal(link_counters(&f->ls)->refused_by_link, refused); /* not judged again */
    assert_int_equal(link_counters(&f->ls)->retries_answered, 1);
    /* the very same frame (same counter): a replay, no ack */
    static uint8_t buf[PROTO_WIRE_MAX];
    size_t len = frame(f, &m, f->counter, buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, len);
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8);
    assert_int_equal(acks_of(got, k, 70, NULL), 0);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY], 1);
    /* a forged retry (wrong key) gets nothing either */
    proto_params_t forger = f->gs;
    forger.key[3] ^= 0x10;
    len = (size_t)proto_encode_frame(&forger, &m, ++f->counter, buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, len);
    tick(f);
    k = drain(f, got, 8);
    assert_int_equal(acks_of(got, k, 70, NULL), 0);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 1);
}

/* Only the last request per channel counts; another op with that seq, an older seq and
 * OP_STATUS are executed. */
static void test_only_the_last_request_per_channel_is_a_retry(void **state)
{
    fx_t *f = *state;
    uint16_t n;
    proto_msg_t a = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, 80);
    a.u.command.airspeed_m_s = 12.0f;
    exchange(f, &a, 80, &n);
    assert_int_equal(n, 1);
    proto_msg_t b = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, 81);
    b.u.command.airspeed_m_s = 14.0f;
    exchange(f, &b, 81, &n);
    assert_int_equal(n, 1);
    /* a status request in between does not displace seq 81 and is itself executed */
    proto_msg_t st = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 81);
    send_msg(f, &st);
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8), status = 0;
    for (int j = 0; j < k; j++) status += got[j].channel == PROTO_CH_STATUS;
    assert_int_equal(status, 1);
    assert_int_equal(acks_of(got, k, 81, NULL), 1);
    exchange(f, &b, 81, &n);
    assert_int_equal(n, 0); /* retry of 81 */
    exchange(f, &a, 80, &n);
    assert_int_equal(n, 1); /* 80 is older: a new request */
    proto_msg_t c = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 80);
    exchange(f, &c, 80, &n);
    assert_int_equal(n, 1); /* same seq, other op: a new request */
    assert_int_equal(link_counters(&f->ls)->retries_answered, 1);
}

/* The request and its retry in the same tick: one command, two identical acks. */
static void test_request_and_its_retry_in_one_tick(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED, 90);
    m.u.command.airspeed_m_s = 15.0f;
    send_msg(f, &m);
    send_msg(f, &m);
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1);
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8);
    aeroctl_msgs_ack_t acks[2];
    int c = 0;
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK && c < 2) acks[c++] = got[j].u.ack;
    assert_int_equal(c, 2);
    assert_memory_equal(&acks[0], &acks[1], sizeof acks[0]);
    assert_int_equal(acks[0].result, AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 1);
}

static void test_ack_frame_fits_the_reserve_per_ack(void **state)
{
    (void)state;
    /* LINK_ACK_WIRE_MAX must cover one ack frame: id + LCM + CRC, COBS overhead, delimiter */
    size_t raw = 1u + proto_channel_table[PROTO_CH_ACK].lcm_bytes + PROTO_CRC_BYTES;
    assert_true(raw + (raw + 253u) / 254u + 1u <= LINK_ACK_WIRE_MAX);
}

static void test_more_requests_than_a_tick_takes_wait_in_the_inbox(void **state)
{
    fx_t *f = *state;
    for (int i = 0; i < APP_MAX_CMDS_PER_TICK + 3; i++) {
        proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 300 + i);
        send_msg(f, &m);
    }
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, APP_MAX_CMDS_PER_TICK);
    tick(f);
    /* the tick's acks wait for their tags: only as many requests are decoded as their acks
     * find tag slots (one stays for a status); the rest waits in the inbox, nothing is lost */
    unsigned pending = link_tx_tags_pending(&f->ls);
    assert_true(pending > 0);
    link_rx(&f->ls, &f->lp, &f->app, NULL, 0);
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, LINK_TAG_SLOTS - 1u - pending);
    assert_int_equal(in.cmds[0].seq, 300 + APP_MAX_CMDS_PER_TICK);
    int seen = APP_MAX_CMDS_PER_TICK + in.n_cmds;
    for (int t = 0; t < 200 && seen < APP_MAX_CMDS_PER_TICK + 3; t++) {
        tick(f);
        link_rx(&f->ls, &f->lp, &f->app, NULL, 0);
        link_fill_in(&f->ls, &in);
        seen += in.n_cmds;
    }
    assert_int_equal(seen, APP_MAX_CMDS_PER_TICK + 3);
    tick(f);
    static proto_msg_t got[64];
    int k = drain(f, got, 64), acks = 0;
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK) assert_int_equal(got[j].u.ack.seq, 300 + acks++);
    assert_int_equal(acks, APP_MAX_CMDS_PER_TICK + 3);
    assert_int_equal(link_counters(&f->ls)->acks_dropped, 0);
}

static void test_hil_sensor_frames_are_handed_out_one_per_take(void **state)
{
    fx_t *f = *state;
    f->lp.hil_input = true;
    for (int i = 0; i < 2; i++) {
        proto_msg_t m;
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_HIL_SENSOR;
        m.u.hil_sensor.tick = 10 + i;
        m.u.hil_sensor.enc_raw_counts[1] = 65535;
        send_msg(f, &m);
    }
    aeroctl_msgs_hil_sensor_t h;
    assert_true(link_take_hil_sensor(&f->ls, &h));
    assert_int_equal(h.tick, 10);
    assert_false(link_take_hil_sensor(&f->ls, &h));
    link_rx(&f->ls, &f->lp, &f->app, NULL, 0);
    assert_true(link_take_hil_sensor(&f->ls, &h));
    assert_int_equal(h.tick, 11);
    assert_int_equal(h.enc_raw_counts[1], 65535);
    assert_int_equal(link_tx_hil_actuator(&f->ls, &f->lp, 11, 1512.5f), 0);
    proto_msg_t got[2];
    assert_int_equal(drain(f, got, 2), 1);
    assert_int_equal(got[0].channel, PROTO_CH_HIL_ACTUATOR);
    assert_true(got[0].u.hil_actuator.servo_pulse_us == 1512.5f);
}

static void test_hil_sensor_frames_without_hil_input_are_ignored_and_never_block(void **state)
{
    fx_t *f = *state; /* hil_input false: every board but a HIL one */
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_HIL_SENSOR;
    m.u.hil_sensor.tick = 3;
    send_msg(f, &m);
    send_msg(f, &m);
    proto_msg_t c = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_ARM, 9);
    send_msg(f, &c);
    aeroctl_msgs_hil_sensor_t h;
    assert_false(link_take_hil_sensor(&f->ls, &h));
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    assert_int_equal(in.n_cmds, 1); /* the command behind the unsigned frames got through */
    assert_int_equal(in.cmds[0].kind, APP_CMD_ARM);
    assert_int_equal(link_counters(&f->ls)->hil_ignored, 2);
}

static void test_periodic_status_every_period(void **state)
{
    fx_t *f = *state;
    f->lp.status_period_ticks = 5;
    int status = 0;
    for (int i = 0; i < 20; i++) {
        tick(f);
        proto_msg_t got[4];
        int k = drain(f, got, 4);
        for (int j = 0; j < k; j++) status += got[j].channel == PROTO_CH_STATUS;
    }
    assert_int_equal(status, 4);
}

static void test_rig_text_parses_and_rejects_bad_input(void **state)
{
    (void)state;
    static const char physical[] =
        "# rig\nmodel_name = nata-1997\nplunge_m_per_count = 1e-05\npitch_counts_per_rev = 10000\n"
        "servo_travel_deg = 32\nservo_rate_limit_rad_per_s = 4.75\nservo_command_resolution_deg = 0.016\n"
        "servo_pwm_frame_hz = 50\nservo_pulse_neutral_us = 1500\nservo_pulse_us_per_deg = 10\n"
        "plunge_travel_m = 0.04\npitch_travel_deg = 28\nstall_positive_deg = 13\nstall_negative_deg = 15\n";
    /* the policy part and the hash as the rendered header has them */
    const app_rig_t *c = &app_rig_config;
    static char good[2048], hex[65];
    for (int i = 0; i < 32; i++) snprintf(hex + 2 * i, 3, "%02x", c->model_sha256[i]);
    snprintf(good, sizeof good,
             "%smodel_sha256 = %s\nairspeed_max_m_s = %.9g\nplunge_margin_fraction = %.9g\npitch_margin_deg = %.9g\n"
             "overrun_limit_periods = %.9g\nheartbeat_timeout_s = %.9g\nglitch_plunge_speed_m_s = %.9g\n"
             "glitch_pitch_rate_rad_s = %.9g\nenc_healthy_after_s = %.9g\ninnov_plunge_counts = %.9g\n"
             "innov_pitch_counts = %.9g\ninnov_filter_s = %.9g\ninnov_persist_s = %.9g\n"
             "excite_max_amplitude_deg = %.9g\ngain_blend_s = %.9g\ntelemetry_decimation_ticks = %.9g\n",
             physical, hex, (double)c->airspeed_max_m_s, (double)c->plunge_margin_fraction, (double)c->pitch_margin_deg,
             (double)c->overrun_limit_periods, (double)c->heartbeat_timeout_s, (double)c->glitch_plunge_speed_m_s,
             (double)c->glitch_pitch_rate_rad_s, (double)c->enc_healthy_after_s, (double)c->innov_plunge_counts,
             (double)c->innov_pitch_counts, (double)c->innov_filter_s, (double)c->innov_persist_s,
             (double)c->excite_max_amplitude_deg, (double)c->gain_blend_s, (double)c->telemetry_decimation_ticks);
    app_rig_t r, ref = app_rig_config;
    char err[128];
    assert_int_equal(app_rig_parse(&r, good, err, sizeof err), 0);
    assert_memory_equal(&r, &ref, sizeof r);
    app_params_t a, b;
    assert_int_equal(app_params_from_rig(&a, &r, 1000.0f, NULL), 0);
    app_params_default(&b, 1000.0f, NULL);
    assert_memory_equal(&a, &b, sizeof a);
    static char bad[sizeof good + 64];
    snprintf(bad, sizeof bad, "%sextra_key = 1\n", good);
    assert_int_equal(app_rig_parse(&r, bad, err, sizeof err), -1);
    assert_non_null(strstr(err, "unknown key: extra_key"));
    assert_int_equal(app_rig_parse(&r, "model_name = x\nplunge_m_per_count = 1e-5\n", err, sizeof err), -1);
    assert_non_null(strstr(err, "missing key"));
    snprintf(bad, sizeof bad, "%s", good);
    char *p = strstr(bad, "= 32");
    p[2] = '-';
    assert_int_equal(app_rig_parse(&r, bad, err, sizeof err), -1);
    assert_non_null(strstr(err, "servo_travel_deg"));
    ref.servo_travel_deg = 0.0f;
    assert_int_equal(app_params_from_rig(&a, &ref, 1000.0f, NULL), -1);
}

/* The tag a ground station computes for a received ack or status: re-encode it (LCM encodes
 * deterministically) with the tag zeroed, SipHash over id | LCM bytes before the tag. */
static int tag_is_valid(const proto_msg_t *got)
{
    uint8_t down_key[PROTO_DOWN_KEY_BYTES], raw[1 + PROTO_LCM_BYTES_STATUS], tag[PROTO_DOWN_TAG_BYTES];
    proto_down_key(KEY, down_key);
    proto_msg_t m = *got;
    const uint8_t *sent = m.channel == PROTO_CH_ACK ? got->u.ack.tag : got->u.status.tag;
    memset(m.channel == PROTO_CH_ACK ? m.u.ack.tag : m.u.status.tag, 0, PROTO_DOWN_TAG_BYTES);
    const proto_channel_info_t *info = &proto_channel_table[m.channel];
    raw[0] = info->id;
    assert_int_equal(proto_lcm_encode(&m, raw + 1, sizeof raw - 1), info->lcm_bytes);
    proto_down_tag(down_key, raw, info->lcm_bytes + 1u - PROTO_DOWN_TAG_BYTES, tag);
    return memcmp(tag, sent, sizeof tag) == 0;
}

/* Every ack and status carries a valid tag; an ack names the counter of the frame it answers,
 * a status the last accepted counter; a flipped byte or another key fails the tag. */
static void test_acks_and_status_are_tagged_and_bound_to_the_request(void **state)
{
    fx_t *f = *state;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 5);
    send_msg(f, &m);
    uint64_t status_counter = f->counter;
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 6);
    send_msg(f, &m);
    uint64_t disarm_counter = f->counter;
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8), acks = 0, status = 0;
    for (int j = 0; j < k; j++) {
        if (got[j].channel == PROTO_CH_ACK) {
            acks++;
            assert_true(tag_is_valid(&got[j]));
            uint64_t want = got[j].u.ack.seq == 5 ? status_counter : disarm_counter;
            assert_true((uint64_t)got[j].u.ack.request_counter == want);
            proto_msg_t bad = got[j];
            bad.u.ack.safety_state ^= 1; /* a forger's edit of a genuine ack */
            assert_false(tag_is_valid(&bad));
            bad = got[j];
            bad.u.ack.request_counter += 1; /* replayed as the answer to another request */
            assert_false(tag_is_valid(&bad));
        } else if (got[j].channel == PROTO_CH_STATUS) {
            status++;
            assert_true(tag_is_valid(&got[j]));
            assert_true((uint64_t)got[j].u.status.rx_counter == disarm_counter);
        }
    }
    assert_int_equal(acks, 2);
    assert_int_equal(status, 1);
}

/* The tags cost at most LINK_TAG_ROUNDS_PER_TICK SipRounds per link_tx: an ack leaves after
 * LINK_ACK_TAG_TICKS ticks, a status after LINK_STATUS_TAG_TICKS, a full tick of requests
 * one ack per few ticks, in order. */
static void test_tags_are_spread_over_ticks_with_a_bounded_cost(void **state)
{
    fx_t *f = *state;
    assert_true(LINK_ACK_TAG_TICKS >= 2u && LINK_STATUS_TAG_TICKS > LINK_ACK_TAG_TICKS);
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 9);
    send_msg(f, &m);
    for (unsigned t = 1; t <= LINK_ACK_TAG_TICKS; t++) {
        tick(f);
        assert_int_equal(link_tx_tags_pending(&f->ls), t < LINK_ACK_TAG_TICKS ? 1 : 0);
        int acks = 0;
        proto_msg_t got[8];
        static proto_rx_state_t rx;
        proto_rx_init(&rx);
        const uint8_t *bytes;
        size_t n = link_tx_peek(&f->ls, &bytes), used;
        while (n && proto_rx_step(&rx, &f->gs, bytes, n, &used, &got[0]) == 1) {
            bytes += used;
            n -= used;
            acks += got[0].channel == PROTO_CH_ACK;
        }
        link_tx_consume(&f->ls, link_tx_peek(&f->ls, &bytes));
        assert_int_equal(acks, t < LINK_ACK_TAG_TICKS ? 0 : 1);
    }
    /* a full tick of requests and a status: every ack, in order, none dropped, no tick over budget */
    for (int i = 0; i < APP_MAX_CMDS_PER_TICK; i++) {
        m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 20 + i);
        send_msg(f, &m);
    }
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 40);
    send_msg(f, &m);
    unsigned ticks = 0;
    int acks = 0, status = 0;
    while (acks + status < APP_MAX_CMDS_PER_TICK + 2 && ticks < 500) {
        link_rx(&f->ls, &f->lp, &f->app, NULL, 0);
        tick(f);
        ticks++;
        assert_true(link_tx_tag(&f->ls, 0) == 0); /* nothing is done without budget */
        const uint8_t *bytes;
        size_t n = link_tx_peek(&f->ls, &bytes), used;
        static proto_rx_state_t rx;
        proto_rx_init(&rx);
        proto_msg_t one;
        while (n && proto_rx_step(&rx, &f->gs, bytes, n, &used, &one) == 1) {
            bytes += used;
            n -= used;
            if (one.channel == PROTO_CH_ACK) {
                if (one.u.ack.seq != 40) assert_int_equal(one.u.ack.seq, 20 + acks);
                acks++;
            }
            status += one.channel == PROTO_CH_STATUS;
        }
        link_tx_consume(&f->ls, link_tx_peek(&f->ls, &bytes));
    }
    assert_int_equal(acks, APP_MAX_CMDS_PER_TICK + 1);
    assert_int_equal(status, 1);
    unsigned rounds =
        (APP_MAX_CMDS_PER_TICK + 1u) * LINK_TAG_ROUNDS(PROTO_LCM_BYTES_ACK) + LINK_TAG_ROUNDS(PROTO_LCM_BYTES_STATUS);
    assert_true(ticks >= rounds / LINK_TAG_ROUNDS_PER_TICK);
    assert_int_equal(link_counters(&f->ls)->acks_dropped, 0);
    assert_int_equal(link_counters(&f->ls)->tag_queue_full, 0);
}

static int rx_cmds_now(fx_t *f)
{
    app_in_t in = {0};
    link_fill_in(&f->ls, &in);
    return in.n_cmds;
}

/* Ticks from a command's arrival (armed, rx_units as the STM32's) to its decoding. */
static unsigned ticks_to_decode(fx_t *f, int32_t seq)
{
    static uint8_t buf[PROTO_WIRE_MAX];
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, seq);
    f->app.safety.mode = SAFETY_ARMED;
    size_t n = frame(f, &m, ++f->counter, buf, sizeof buf);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, buf, n), n);
    unsigned ticks = 1;
    while (rx_cmds_now(f) == 0) {
        f->app.safety.mode = SAFETY_ARMED; /* no gains: app_step faults; keep it armed */
        tick(f);
        const uint8_t *out;
        link_tx_consume(&f->ls, link_tx_peek(&f->ls, &out)); /* the board takes what is offered */
        assert_true(ticks < 1000);
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
        ticks++;
    }
    tick(f);
    (void)link_tx_tag(&f->ls, UINT32_MAX); /* the rest out, unread (the board took part of it) */
    f->ls.offer = SIZE_MAX;
    const uint8_t *out;
    link_tx_consume(&f->ls, link_tx_peek(&f->ls, &out));
    return ticks;
}

/* One link job per armed tick (link.h): a board's ticks as main.c runs them, the line
 * delivering at most 200 bytes a tick of a ground station's frames (heartbeats, commands, a
 * status request, a gain entry refused while armed), the board taking what is offered. The
 * wire (every byte handed over, in order) is kept for the ground station's look. */
#define JOB_WIRE_MAX 65536u
typedef struct {
    uint8_t wire[JOB_WIRE_MAX];
    size_t wire_len;
    uint8_t line[8192];
    size_t line_len;
    unsigned max_offered, ticks_with_two_jobs, rx_ticks, send_ticks, frame_ticks, tag_ticks;
    size_t inbox_max; /* the inbox's peak, right after a tick's bytes are copied in */
} job_run_t;

static job_run_t job_runs[2];

static void line_queue(job_run_t *r, fx_t *f, const proto_msg_t *m)
{
    size_t n = frame(f, m, ++f->counter, r->line + r->line_len, sizeof r->line - r->line_len);
    r->line_len += n;
}

/* One board tick; returns the bytes the board took. */
static size_t job_tick(job_run_t *r, fx_t *f)
{
    const size_t line = r->line_len < 200u ? r->line_len : 200u;
    const size_t inbox_before = f->ls.inbox_len + line;
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, r->line, line), line);
    if (inbox_before > r->inbox_max) r->inbox_max = inbox_before;
    memmove(r->line, r->line + line, r->line_len - line);
    r->line_len -= line;
    const int decoding = f->ls.inbox_len != inbox_before || rx_cmds_now(f) != 0;
    const size_t out_before = f->ls.out_len - f->ls.out_start;
    const uint16_t fj_before = f->ls.fj_done;
    const unsigned tags_before = link_tx_tags_pending(&f->ls) - f->ls.tag_done;
    tick(f);
    const uint8_t *b;
    const size_t n = link_tx_peek(&f->ls, &b);
    assert_true(r->wire_len + n <= JOB_WIRE_MAX);
    memcpy(r->wire + r->wire_len, b, n);
    r->wire_len += n;
    link_tx_consume(&f->ls, n);
    if (f->lp.tick_jobs && f->app.safety.mode != SAFETY_DISARMED) {
        const int framing = f->ls.fj_done != fj_before || (f->ls.out_len - f->ls.out_start) + n > out_before;
        const int tagging = link_tx_tags_pending(&f->ls) - f->ls.tag_done < tags_before;
        r->max_offered = n > r->max_offered ? (unsigned)n : r->max_offered;
        r->ticks_with_two_jobs += (decoding + (n != 0u) + framing + tagging) > 1;
        r->rx_ticks += decoding != 0;
        r->send_ticks += n != 0u;
        r->frame_ticks += framing != 0;
        r->tag_ticks += tagging != 0;
    }
    return n;
}

/* The scenario (the tick-cost image's kind of traffic): armed (no gains: the fixture keeps the
 * mode), telemetry at decimation `dec`, a status every 250 ticks, a heartbeat every 50, a
 * command every 150 ticks, a status request at tick 120, a gain entry (cut, NACKed) at 200. */
static void job_scenario(job_run_t *r, fx_t *f, bool jobs, uint16_t dec, unsigned ticks)
{
    memset(r, 0, sizeof *r);
    f->lp.tick_jobs = jobs;
    f->lp.rx_units = LINK_RX_UNITS_ARMED;
    f->lp.status_period_ticks = 250;
    proto_params_set_key(&f->lp.proto, KEY);
    f->app.decimation = dec;
    f->app.tlm_countdown = 0;
    for (unsigned k = 0; k < ticks; k++) {
        f->app.safety.mode = SAFETY_ARMED;
        if (k % 50u == 10u) {
            proto_msg_t hb = heartbeat_msg((int32_t)k, link_boot_id(&f->ls));
            line_queue(r, f, &hb);
        }
        if (k % 150u == 5u) {
            proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, (int32_t)(1000 + k));
            line_queue(r, f, &m);
        }
        if (k == 120u) {
            proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 7);
            line_queue(r, f, &m);
        }
        if (k == 200u) {
            proto_msg_t m = entry_msg(0, 1);
            line_queue(r, f, &m);
        }
        (void)job_tick(r, f);
    }
}

/* Nothing left on the line, in the inbox, in the tag queue or to send (telemetry aside). */
static bool job_quiet(const job_run_t *r, const fx_t *f)
{
    return r->line_len == 0u && f->ls.inbox_len == 0u && !f->ls.rx.job.active && f->ls.tag_count == 0u &&
        !f->ls.status_due && f->ls.out_len == f->ls.out_start && f->ls.fj == LINK_FJ_NONE && f->ls.tlm_count == 0u;
}

/* The frames on a wire, as the ground station decodes them; each frame's wire bytes at
 * wire + at[k], len[k]. */
static int wire_frames(const job_run_t *r, fx_t *f, proto_msg_t *msgs, size_t *at, size_t *len, int max)
{
    static proto_rx_state_t rx;
    proto_rx_init(&rx);
    size_t pos = 0;
    int k = 0;
    while (pos < r->wire_len && k < max) {
        size_t used = 0;
        if (proto_rx_step(&rx, &f->gs, r->wire + pos, r->wire_len - pos, &used, &msgs[k]) != 1) break;
        at[k] = pos;
        len[k] = used;
        pos += used;
        k++;
    }
    assert_int_equal(pos, r->wire_len); /* every byte is part of a frame */
    assert_int_equal(sum_rx_errors_zero(&rx), 1);
    return k;
}

/* With jobs no tick does two of receive, hand-over, framing and tags; a hand-over is at most
 * LINK_JOB_SEND_BYTES; every frame goes out whole, none lost, in order: the telemetry frames
 * byte for byte those of the link without jobs, the acks of every request in request order,
 * every status. */
static void test_armed_ticks_do_one_link_job_and_lose_no_frame(void **state)
{
    fx_t *f = *state;
    static fx_t plain_fx;
    plain_fx = *f;
    job_scenario(&job_runs[0], &plain_fx, false, 10, 600);
    job_scenario(&job_runs[1], f, true, 10, 600);
    /* what is still on the line, in the inbox or being sent goes out in the ticks after (no
     * more telemetry) */
    f->lp.status_period_ticks = plain_fx.lp.status_period_ticks = 0;
    f->app.decimation = plain_fx.app.decimation = 60000;
    f->app.tlm_countdown = plain_fx.app.tlm_countdown = 60000;
    for (unsigned k = 0; k < 2000u && !job_quiet(&job_runs[1], f); k++) {
        f->app.safety.mode = SAFETY_ARMED;
        (void)job_tick(&job_runs[1], f);
    }
    for (unsigned k = 0; k < 2000u && !job_quiet(&job_runs[0], &plain_fx); k++) {
        plain_fx.app.safety.mode = SAFETY_ARMED;
        (void)job_tick(&job_runs[0], &plain_fx);
    }
    assert_true(job_quiet(&job_runs[0], &plain_fx) && job_quiet(&job_runs[1], f));
    const job_run_t *r = &job_runs[1];
    assert_int_equal(r->ticks_with_two_jobs, 0);
    assert_true(r->max_offered <= LINK_JOB_SEND_BYTES);
    assert_true(r->rx_ticks > 0 && r->send_ticks > 0 && r->frame_ticks > 0 && r->tag_ticks > 0);
    assert_int_equal(link_counters(&f->ls)->jobs_over, 0);
    assert_int_equal(link_counters(&f->ls)->tlm_dropped, 0);
    assert_int_equal(link_counters(&f->ls)->acks_dropped, 0);
    assert_int_equal(link_counters(&f->ls)->status_dropped, 0);
    static proto_msg_t msgs[2][256];
    static size_t at[2][256], len[2][256];
    int n[2];
    for (int j = 0; j < 2; j++) n[j] = wire_frames(&job_runs[j], j ? f : &plain_fx, msgs[j], at[j], len[j], 256);
    int tlm[2] = {0, 0}, acks[2] = {0, 0}, status[2] = {0, 0};
    int32_t ack_seq[2][32];
    static size_t tlm_idx[2][128];
    for (int j = 0; j < 2; j++) {
        for (int k = 0; k < n[j]; k++) {
            if (msgs[j][k].channel == PROTO_CH_TELEMETRY) tlm_idx[j][tlm[j]++] = (size_t)k;
            if (msgs[j][k].channel == PROTO_CH_ACK) {
                assert_true(tag_is_valid(&msgs[j][k]));
                ack_seq[j][acks[j]++] = msgs[j][k].u.ack.seq;
            }
            if (msgs[j][k].channel == PROTO_CH_STATUS) {
                assert_true(tag_is_valid(&msgs[j][k]));
                status[j]++;
            }
        }
    }
    assert_int_equal(tlm[0], 60); /* 600 ticks at decimation 10 */
    assert_int_equal(tlm[1], tlm[0]);
    for (int i = 0; i < tlm[0]; i++) {
        const size_t a = tlm_idx[0][i], b = tlm_idx[1][i];
        assert_int_equal(len[1][b], len[0][a]);
        assert_memory_equal(job_runs[1].wire + at[1][b], job_runs[0].wire + at[0][a], len[0][a]);
    }
    assert_int_equal(acks[0], 6); /* 4 commands, the status request, the cut entry's NACK */
    assert_int_equal(acks[1], acks[0]);
    assert_memory_equal(ack_seq[1], ack_seq[0], sizeof ack_seq[0][0] * (size_t)acks[0]);
    assert_int_equal(status[1], status[0]);
    assert_int_equal(status[0], 4); /* periodic at ticks 0, 250 and 500, the one requested */
}

/* The telemetry tick does its frame's fields and LCM encoding only: what arrives waits in the
 * inbox, nothing is offered, the frame waits in a slot; the next ticks frame it in
 * LINK_JOB_FRAME_BYTES pieces and hand it over in LINK_JOB_SEND_BYTES pieces. Disarmed, a
 * tick does everything at once again, starting with what the jobs left. */
static void test_telemetry_tick_stages_its_frame_and_later_ticks_send_it(void **state)
{
    fx_t *f = *state;
    static uint8_t buf[PROTO_WIRE_MAX];
    f->lp.tick_jobs = true;
    f->app.decimation = 20;
    f->app.tlm_countdown = 0;
    f->app.safety.mode = SAFETY_ARMED;
    assert_true(app_telemetry_due(&f->app));
    proto_msg_t m = heartbeat_msg(50, link_boot_id(&f->ls)); /* no answer to frame */
    size_t n = frame(f, &m, ++f->counter, buf, sizeof buf);
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, buf, n), n);
    assert_int_equal(rx_cmds_now(f), 0);
    assert_int_equal(f->ls.inbox_len, n);
    tick(f);
    assert_true(f->out.telemetry_ready);
    assert_int_equal(f->ls.tlm_count, 1);
    const uint8_t *out;
    assert_int_equal(link_tx_peek(&f->ls, &out), 0);
    /* then: receiving and the frame job take turns (receiving first) */
    unsigned frame_ticks = 0, send_ticks = 0;
    size_t sent = 0;
    for (int k = 0; k < 12 && sent == 0; k++) {
        f->app.safety.mode = SAFETY_ARMED;
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
        const uint16_t done = f->ls.fj_done;
        const uint8_t job = f->ls.job;
        tick(f);
        if (job == LINK_JOB_FRAME) {
            frame_ticks++;
            assert_true(f->ls.fj == LINK_FJ_NONE || f->ls.fj_done == (uint16_t)(done + LINK_JOB_FRAME_BYTES) ||
                        f->ls.fj_done == LINK_JOB_FRAME_BYTES);
        }
        size_t k2 = link_tx_peek(&f->ls, &out);
        if (job == LINK_JOB_SEND) {
            send_ticks++;
            assert_int_equal(k2, LINK_JOB_SEND_BYTES < PROTO_WIRE_MAX ? LINK_JOB_SEND_BYTES : k2);
            memcpy(buf, out, k2);
            link_tx_consume(&f->ls, k2);
            sent = k2;
        } else {
            assert_int_equal(k2, 0);
        }
    }
    const size_t raw = LINK_TLM_RAW + PROTO_CRC_BYTES;
    assert_int_equal(frame_ticks, (LINK_TLM_RAW + LINK_JOB_FRAME_BYTES - 1u) / LINK_JOB_FRAME_BYTES);
    assert_int_equal(send_ticks, 1);
    assert_int_equal(f->ls.out_len - f->ls.out_start, raw + 2u - sent); /* the rest next SEND */
    /* disarmed: the rest at once */
    f->app.safety.mode = SAFETY_DISARMED;
    assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
    tick(f);
    n = link_tx_peek(&f->ls, &out);
    assert_true(n >= raw + 2u - sent);
    memcpy(buf + sent, out, raw + 2u - sent);
    proto_rx_state_t rx;
    proto_rx_init(&rx);
    proto_msg_t got;
    size_t used = 0;
    assert_int_equal(proto_rx_step(&rx, &f->gs, buf, raw + 2u, &used, &got), 1);
    assert_int_equal(got.channel, PROTO_CH_TELEMETRY);
    assert_int_equal(used, raw + 2u);
}

/* A DISARM sent while armed: checked in rx_units slices over the ticks receiving gets (a
 * command's receiving goes first while a telemetry slot stays free). At decimation 10 it takes
 * JOBS_DISARM_TICKS ticks with jobs against 30 without (33 with the sending ticks alone of
 * before), and never stalls while frames are sent. */
#define JOBS_DISARM_TICKS 42u
static void test_jobs_delay_an_armed_command_by_a_bounded_number_of_ticks(void **state)
{
    fx_t *f = *state;
    f->lp.rx_units = LINK_RX_UNITS_ARMED;
    proto_params_set_key(&f->lp.proto, KEY);
    f->app.decimation = 10;
    f->app.safety.mode = SAFETY_ARMED;
    const unsigned plain = ticks_to_decode(f, 90);
    f->lp.tick_jobs = true;
    const unsigned jobs = ticks_to_decode(f, 91);
    print_message("DISARM armed: %u ticks without jobs, %u with\n", plain, jobs);
    assert_int_equal(plain, 30);
    assert_int_equal(jobs, JOBS_DISARM_TICKS);
}

/* Below LINK_JOB_MIN_DECIMATION (decimation 1: a frame every tick) the jobs cannot keep up, and
 * the link does everything at once in every tick, as without them: a telemetry tick decodes what
 * it gets, everything is offered, every frame goes out in order and nothing is lost. */
static void test_jobs_below_their_decimation_do_everything_at_once(void **state)
{
    fx_t *f = *state;
    job_scenario(&job_runs[1], f, true, LINK_JOB_MIN_DECIMATION - 1u, 300);
    assert_int_equal(job_runs[1].max_offered > LINK_JOB_SEND_BYTES, 1); /* whole frames at once */
    job_scenario(&job_runs[1], f, true, 1, 300);
    assert_int_equal(job_runs[1].max_offered > LINK_JOB_SEND_BYTES, 1);
    f->app.decimation = 60000; /* then what is left goes out */
    f->app.tlm_countdown = 60000;
    for (unsigned k = 0; k < 2000u && !job_quiet(&job_runs[1], f); k++) {
        f->app.safety.mode = SAFETY_ARMED;
        (void)job_tick(&job_runs[1], f);
    }
    assert_true(job_quiet(&job_runs[1], f));
    assert_int_equal(link_counters(&f->ls)->jobs_over, 0);
    assert_int_equal(link_counters(&f->ls)->tlm_dropped, 0);
    static proto_msg_t msgs[512];
    static size_t at[512], len[512];
    int n = wire_frames(&job_runs[1], f, msgs, at, len, 512);
    int tlm = 0, acks = 0;
    int64_t last = -1;
    for (int k = 0; k < n; k++) {
        if (msgs[k].channel == PROTO_CH_TELEMETRY) {
            assert_true(msgs[k].u.telemetry.tick > last); /* in order */
            last = msgs[k].u.telemetry.tick;
            tlm++;
        }
        acks += msgs[k].channel == PROTO_CH_ACK;
    }
    assert_true(tlm >= 300);
    assert_int_equal(acks, 4); /* 2 commands, the status request, the cut entry's NACK: all decoded */
}

/* A board that takes nothing for a while (the link dead): the jobs hand over first, telemetry
 * waits in its slots, then a frame without a slot is framed at once and more than half the
 * outbox waiting is offered at once (jobs_over), a frame without room is dropped and counted as
 * without jobs; once the board takes bytes again the wire carries whole frames only. */
static void test_jobs_behind_a_dead_link_fall_back_and_recover(void **state)
{
    fx_t *f = *state;
    static uint8_t wire[JOB_WIRE_MAX];
    f->lp.tick_jobs = true;
    f->app.decimation = 10;
    f->app.tlm_countdown = 0;
    for (unsigned k = 0; k < 400u; k++) {
        f->app.safety.mode = SAFETY_ARMED;
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
        tick(f); /* the board takes nothing */
    }
    assert_true(link_counters(&f->ls)->jobs_over > 0);
    assert_true(link_counters(&f->ls)->tlm_dropped > 0);
    size_t got = 0;
    for (unsigned k = 0; k < 200u; k++) {
        f->app.safety.mode = SAFETY_ARMED;
        assert_int_equal(link_rx(&f->ls, &f->lp, &f->app, NULL, 0), 0);
        tick(f);
        const uint8_t *b;
        const size_t n = link_tx_peek(&f->ls, &b);
        assert_true(got + n <= sizeof wire);
        memcpy(wire + got, b, n);
        got += n;
        link_tx_consume(&f->ls, n);
    }
    static proto_rx_state_t rx;
    proto_rx_init(&rx);
    size_t pos = 0, used = 0;
    proto_msg_t m;
    int frames = 0;
    while (pos < got && proto_rx_step(&rx, &f->gs, wire + pos, got - pos, &used, &m) == 1) {
        pos += used;
        frames++;
    }
    assert_true(frames > 20);
    assert_int_equal(sum_rx_errors_zero(&rx), 1);
}

/* Three gain entries sent back to back while armed (the tick-cost image's upload attempt, 200 B
 * a tick at line rate): the bytes of the cut entries are skipped first like a command's (while
 * a telemetry slot stays free and little waits to be handed over); every entry is refused,
 * nothing is framed at once. */
static void test_jobs_skip_cut_entries_before_sending(void **state)
{
    fx_t *f = *state;
    job_run_t *r = &job_runs[1];
    memset(r, 0, sizeof *r);
    f->lp.tick_jobs = true;
    f->lp.rx_units = LINK_RX_UNITS_ARMED;
    proto_params_set_key(&f->lp.proto, KEY);
    f->app.decimation = 10;
    f->app.tlm_countdown = 0;
    for (int16_t i = 0; i < 3; i++) {
        proto_msg_t m = entry_msg(i, 3);
        line_queue(r, f, &m);
    }
    for (unsigned k = 0; k < 80u; k++) {
        f->app.safety.mode = SAFETY_ARMED;
        (void)job_tick(r, f);
    }
    assert_int_equal(link_counters(&f->ls)->entries_cut_refused, 3);
    assert_int_equal(link_counters(&f->ls)->jobs_over, 0);
    assert_true(r->inbox_max <= 2000u); /* 1,602 B; 3,002 when the skipping took turns with sending */
}

/* Without tick_jobs (host, HIL) an armed telemetry tick decodes what it gets, as always. */
static void test_without_jobs_telemetry_ticks_decode(void **state)
{
    fx_t *f = *state;
    f->app.safety.mode = SAFETY_ARMED;
    f->app.tlm_countdown = 0;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP, 70);
    send_msg(f, &m);
    assert_int_equal(rx_cmds_now(f), 1);
}

/* One replay counter for every tool: a tool whose clock was fast (its own sender id) locked
 * every other tool out until their clocks passed it, DISARM included; and a far-future
 * counter of a tool sharing the id was accepted (then persisted). Counters are
 * sender << 56 | time [us]. These tests start without a time (setup_no_time) and give the
 * firmware its time with the bridge's heartbeat (sender 1) at T_NOW. */
#define T_NOW UINT64_C(1766500000000000) /* 2025-12-23, microseconds since 1970 */
static uint64_t sender_counter(uint64_t sender, uint64_t t_us) { return (sender << 56) | t_us; }

static int8_t send_at(fx_t *f, proto_msg_t *m, uint64_t counter, aeroctl_msgs_ack_t *ack)
{
    static uint8_t buf[PROTO_WIRE_MAX];
    size_t n = frame(f, m, counter, buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, n);
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8);
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_ACK && got[j].u.ack.seq == m->u.command.seq) {
            assert_true(tag_is_valid(&got[j]));
            if (ack) *ack = got[j].u.ack;
            return got[j].u.ack.result;
        }
    return -1; /* no answer */
}

static void test_each_sender_has_its_own_replay_window(void **state)
{
    fx_t *f = *state;
    send_heartbeat_at(f, sender_counter(1, T_NOW), link_boot_id(&f->ls));
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 1);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    /* a tool on another PC, its clock 3 s fast, with its own id */
    m.u.command.seq = 2;
    assert_int_equal(send_at(f, &m, sender_counter(2, T_NOW + 3000000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    /* the tools of this PC go on signing with their own clock: accepted (one shared counter
     * refused these as replays for 3 s) */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 3);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 1000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 4);
    assert_int_equal(send_at(f, &m, sender_counter(2, T_NOW + 3000001u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    /* within one sender, an older counter is still a replay (no answer) */
    m.u.command.seq = 5;
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 500u), NULL), -1);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY], 1);
    /* each window is what the replay store persists */
    assert_true(link_replay_windows(&f->ls)[0] == sender_counter(0, T_NOW + 1000u));
    assert_true(link_replay_windows(&f->ls)[1] == sender_counter(1, T_NOW));
    assert_true(link_replay_windows(&f->ls)[2] == sender_counter(2, T_NOW + 3000001u));
    assert_int_equal(link_take_replay_advanced(&f->ls), (1u << 0) | (1u << 1) | (1u << 2));
    assert_int_equal(link_take_replay_advanced(&f->ls), 0);
    /* a sender id without a window (15: the replay store's boot counter; 16): refused */
    m.u.command.seq = 6;
    assert_int_equal(send_at(f, &m, sender_counter(15, T_NOW + 2000u), NULL), -1);
    assert_int_equal(send_at(f, &m, sender_counter(16, T_NOW + 2000u), NULL), -1);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY], 3);
}

static void test_a_counter_far_ahead_of_the_firmware_time_is_refused_naming_the_clock(void **state)
{
    fx_t *f = *state;
    send_heartbeat_at(f, sender_counter(1, T_NOW), link_boot_id(&f->ls));
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 1);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    (void)link_take_replay_advanced(&f->ls);
    /* a tool of the same id whose clock is 50 s fast: refused with how far ahead (a tagged
     * ack bound to its counter), not executed, its sender's window untouched */
    aeroctl_msgs_ack_t ack;
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 2);
    uint64_t fast = sender_counter(0, T_NOW + 50000000u);
    assert_int_equal(send_at(f, &m, fast, &ack), AEROCTL_MSGS_ACK_T_NACK_CLOCK_AHEAD);
    assert_true((uint64_t)ack.request_counter == fast);
    assert_true(ack.limit_value > 49.0f && ack.limit_value < 50.1f);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_CLOCK_AHEAD], 1);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_AUTH] + link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY],
                     0);
    assert_true(link_replay_windows(&f->ls)[0] == sender_counter(0, T_NOW));
    assert_int_equal(link_take_replay_advanced(&f->ls), 0); /* nothing for the replay store */
    assert_int_equal(link_counters(&f->ls)->retries_answered, 0);
    /* the correct tools are not locked out: the same seq with a right clock executes (the
     * refusal is not remembered as that seq's answer) */
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 2000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 0);
    /* within the tolerance (a clock 4 s fast): accepted */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 3);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 4000000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    /* a heartbeat signed ahead, not echoing the boot id (another ground station's), is
     * counted, never answered, never a heartbeat, never the time */
    static uint8_t buf[PROTO_WIRE_MAX];
    proto_msg_t hb = heartbeat_msg(2, 0);
    size_t n = frame(f, &hb, sender_counter(1, T_NOW + 90000000u), buf, sizeof buf);
    link_rx(&f->ls, &f->lp, &f->app, buf, n);
    assert_int_equal(f->ls.n_cmds, 0);
    tick(f);
    proto_msg_t got[8];
    (void)drain(f, got, 8);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_CLOCK_AHEAD], 2);
    /* once the firmware's time has passed the refused frame, a recorded copy of it is still
     * refused (a replay), not executed late */
    app_in_t in;
    memset(&in, 0, sizeof in);
    in.tick = ++f->tick;
    link_fill_in(&f->ls, &in);
    assert_int_equal(app_step(&f->app, &f->ap, &in, &f->out), 0);
    link_tx(&f->ls, &f->lp, &f->app, &f->ap, &f->out, in.tick, (uint64_t)in.tick * 1000u + 60000000u);
    (void)drain(f, got, 8);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 2);
    assert_int_equal(send_at(f, &m, fast, NULL), -1);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_REPLAY], 1);
}

/* Before the firmware has a time it accepts no signed frame but a heartbeat echoing this
 * boot's id: a command is refused NACK_NO_TIME (tagged, bound to its counter, not executed,
 * not remembered), a heartbeat naming no boot or another boot is counted; none of them moves a
 * window. The echoing heartbeat gives the time; the same request signed again executes. */
static void test_nothing_signed_is_taken_before_a_heartbeat_echoing_the_boot_id(void **state)
{
    fx_t *f = *state;
    link_set_boot_id(&f->ls, 7);
    assert_false(link_time_known(&f->ls));
    aeroctl_msgs_ack_t ack;
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 1);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW), &ack), AEROCTL_MSGS_ACK_T_NACK_NO_TIME);
    assert_true((uint64_t)ack.request_counter == sender_counter(0, T_NOW));
    send_heartbeat_at(f, sender_counter(1, T_NOW), 0);      /* a sender that has seen no status */
    send_heartbeat_at(f, sender_counter(1, T_NOW + 1u), 6); /* an earlier boot's */
    assert_int_equal(f->ls.n_cmds, 0);
    assert_false(link_time_known(&f->ls));
    assert_int_equal(link_counters(&f->ls)->refused_no_time, 3);
    for (unsigned i = 0; i < PROTO_SENDERS; i++) assert_true(link_replay_windows(&f->ls)[i] == 0u);
    assert_int_equal(link_take_replay_advanced(&f->ls), 0);
    /* the status the firmware publishes names the boot, under its tag */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 2);
    (void)send_at(f, &m, sender_counter(0, T_NOW + 2u), NULL);
    link_rx(&f->ls, &f->lp, &f->app, NULL, 0);
    f->ls.status_requested = true;
    tick(f);
    proto_msg_t got[8];
    int k = drain(f, got, 8), status = 0;
    for (int j = 0; j < k; j++)
        if (got[j].channel == PROTO_CH_STATUS) {
            status++;
            assert_true(tag_is_valid(&got[j]));
            assert_int_equal(got[j].u.status.boot_id, 7);
        }
    assert_int_equal(status, 1);
    send_heartbeat_at(f, sender_counter(1, T_NOW + 3u), 7);
    assert_int_equal(f->ls.n_cmds, 1); /* the heartbeat */
    assert_true(link_time_known(&f->ls));
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 1);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 4u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(link_counters(&f->ls)->retries_answered, 0);
}

/* After a reboot (boot id 2, floors from storage) an authentic frame recorded in the boot
 * before, above the persisted floor (the residual window), arrives first. It cannot set the
 * firmware's time (a heartbeat of boot 1, or a command), so the bridge's heartbeat of this boot
 * does, and a correctly clocked tool is accepted. (Anchored on the first signed frame, the
 * replayed one put the time 60 s in the past and refused every correct tool as clock-ahead for
 * the whole boot.) */
static void test_a_replayed_frame_after_a_reboot_does_not_set_the_time(void **state)
{
    fx_t *f = *state;
    const uint64_t t_old = T_NOW - 60000000u;
    link_set_replay_floor(&f->ls, sender_counter(1, t_old - 1000000u));
    link_set_replay_floor(&f->ls, sender_counter(0, t_old - 1000000u));
    link_set_boot_id(&f->ls, 2);
    /* recorded in boot 1: a heartbeat and a command, above the floors */
    send_heartbeat_at(f, sender_counter(1, t_old), 1);
    proto_msg_t m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 1);
    assert_int_equal(send_at(f, &m, sender_counter(0, t_old), NULL), AEROCTL_MSGS_ACK_T_NACK_NO_TIME);
    assert_false(link_time_known(&f->ls));
    /* this boot's bridge, then a correct tool */
    send_heartbeat_at(f, sender_counter(1, T_NOW), 2);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_DISARM, 2);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 1000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_CLOCK_AHEAD], 0);
    /* the firmware's time follows this boot's heartbeats forward (a PC clock stepped 30 s
     * forward), not one that does not echo the boot */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 3);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 9000000u), NULL), AEROCTL_MSGS_ACK_T_NACK_CLOCK_AHEAD);
    send_heartbeat_at(f, sender_counter(2, T_NOW + 30000000u), 0); /* refused: 30 s ahead */
    assert_int_equal(link_rx_counters(&f->ls)->err[PROTO_ERR_CLOCK_AHEAD], 2);
    send_heartbeat_at(f, sender_counter(1, T_NOW + 30000000u), 2); /* the time moves */
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 4);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 34000000u), NULL), AEROCTL_MSGS_ACK_T_RESULT_OK);
    m = cmd_msg(AEROCTL_MSGS_COMMAND_T_OP_STATUS, 5);
    assert_int_equal(send_at(f, &m, sender_counter(0, T_NOW + 40000000u), NULL), AEROCTL_MSGS_ACK_T_NACK_CLOCK_AHEAD);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_every_command_op_becomes_its_app_cmd, setup),
        cmocka_unit_test_setup(test_acks_and_status_are_tagged_and_bound_to_the_request, setup),
        cmocka_unit_test_setup(test_tags_are_spread_over_ticks_with_a_bounded_cost, setup),
        cmocka_unit_test_setup(test_armed_ticks_do_one_link_job_and_lose_no_frame, setup),
        cmocka_unit_test_setup(test_telemetry_tick_stages_its_frame_and_later_ticks_send_it, setup),
        cmocka_unit_test_setup(test_without_jobs_telemetry_ticks_decode, setup),
        cmocka_unit_test_setup(test_jobs_skip_cut_entries_before_sending, setup),
        cmocka_unit_test_setup(test_jobs_delay_an_armed_command_by_a_bounded_number_of_ticks, setup),
        cmocka_unit_test_setup(test_jobs_below_their_decimation_do_everything_at_once, setup),
        cmocka_unit_test_setup(test_jobs_behind_a_dead_link_fall_back_and_recover, setup),
        cmocka_unit_test_setup(test_prbs_excitation_from_the_wire, setup),
        cmocka_unit_test_setup(test_heartbeat_becomes_app_heartbeat_and_is_not_acked, setup),
        cmocka_unit_test_setup(test_arm_with_wrong_expected_hash_is_nacked_by_the_link, setup),
        cmocka_unit_test_setup(test_arm_for_another_rig_model_is_nacked_and_status_names_the_rig, setup),
        cmocka_unit_test_setup(test_refused_arm_ack_carries_the_refusal_and_the_measured_values, setup),
        cmocka_unit_test_setup(test_status_request_test_end_and_select_entry, setup),
        cmocka_unit_test_setup(test_gain_entry_while_armed_is_cut_before_authentication, setup),
        cmocka_unit_test_setup(test_gain_entry_cut_when_armed_mid_frame_or_behind_an_arm, setup),
        cmocka_unit_test_setup(test_armed_rx_work_per_call_is_bounded_and_the_command_still_arrives, setup),
        cmocka_unit_test_setup(test_arm_and_a_commit_of_another_set_in_one_tick_never_arm_on_the_other_set, setup),
        cmocka_unit_test_setup(test_test_end_is_refused_on_a_rig_build_and_while_armed, setup),
        cmocka_unit_test_setup(test_each_sender_has_its_own_replay_window, setup_no_time),
        cmocka_unit_test_setup(test_a_counter_far_ahead_of_the_firmware_time_is_refused_naming_the_clock,
                               setup_no_time),
        cmocka_unit_test_setup(test_nothing_signed_is_taken_before_a_heartbeat_echoing_the_boot_id, setup_no_time),
        cmocka_unit_test_setup(test_a_replayed_frame_after_a_reboot_does_not_set_the_time, setup_no_time),
        cmocka_unit_test_setup(test_gain_upload_and_commit_make_the_set_active, setup),
        cmocka_unit_test_setup(test_gain_entry_with_bad_digest_or_sizes_is_nacked_and_counted, setup),
        cmocka_unit_test_setup(test_forged_and_replayed_frames_are_refused_and_counted, setup),
        cmocka_unit_test_setup(test_full_outbox_drops_telemetry_never_acks, setup),
        cmocka_unit_test_setup(test_commit_for_another_rig_model_or_none_is_nacked_and_leaves_the_set_staged, setup),
        cmocka_unit_test_setup(test_retried_commit_gets_the_remembered_ack_and_is_not_executed_again, setup),
        cmocka_unit_test_setup(test_retried_refusal_gets_the_same_nack_and_replays_stay_refused, setup),
        cmocka_unit_test_setup(test_only_the_last_request_per_channel_is_a_retry, setup),
        cmocka_unit_test_setup(test_request_and_its_retry_in_one_tick, setup),
        cmocka_unit_test_setup(test_ack_frame_fits_the_reserve_per_ack, setup),
        cmocka_unit_test_setup(test_more_requests_than_a_tick_takes_wait_in_the_inbox, setup),
        cmocka_unit_test_setup(test_hil_sensor_frames_are_handed_out_one_per_take, setup),
        cmocka_unit_test_setup(test_hil_sensor_frames_without_hil_input_are_ignored_and_never_block, setup),
        cmocka_unit_test_setup(test_periodic_status_every_period, setup),
        cmocka_unit_test_setup(test_gain_entry_while_not_disarmed_is_refused_before_any_validation, setup),
        cmocka_unit_test(test_rig_text_parses_and_rejects_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
