/* libFuzzer target for the whole rig firmware: link + app + gains + safety +
 * replay store, driven by a small program decoded from the input. The harness holds the test
 * key, so the fuzzer's commands are correctly signed and reach the app, not just the decoder.
 *
 * The first input byte configures the board (bit 0: HIL input, bit 1: emulator ops such as
 * OP_TEST_END, bit 2: the STM32's one link job per armed tick, link.h tick_jobs); the rest is a sequence of ops (first byte of each, mod OP_COUNT; the bytes that follow are
 * the op's arguments; a short input ends the program):
 *   raw bytes into the link (unsigned garbage, a delimiter inside), a signed command with
 *   fuzzer-chosen fields (any op, airspeed, excitation, decimation, ARM hash: the active one or
 *   fuzzer bytes), a signed gain entry (a stable 2-state base entry with fuzzer-chosen index,
 *   count, hash byte, matrix values, Q formats; digest right or wrong), ticks with moving
 *   encoders (per-tick deltas from the input, also jumps and wraps), heartbeats, a replay of the
 *   last signed frame, a reboot (app_init from the gain slots, replay floor from its region),
 *   flash corruption (bytes of a gain slot or the replay region flipped), a power cut during the
 *   next save (write budget), a storage read failure, a HIL sensor frame, a stalled UART (the
 *   outbox is not drained for some ticks, so frames are dropped and counted).
 *
 * Invariants (abort, so libFuzzer reports a crash): the rig arms only on a validated set that an
 * ARM of the same tick named (or, at a release, the pending ARM_ON_RELEASE named) and a signed
 * ARM or ARM_ON_RELEASE frame carried, and that set stays active while armed; the servo pulse is finite and within the travel; OP_TEST_END never ends
 * the program armed; every downlink frame decodes; an ack's result is a known code.
 * Build: FUZZ_FIXED=1 selects the fixed-point core (make fuzz builds both). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "app.h"
#include "link.h"
#include "proto_gain.h"
#include "replay_store.h"
#include "wire_entry.h"
#include "rig_fixture.h" /* app_params_default(): the repository's rig model and policy */

#define KEYB         0x3Bu
#define TICK_HZ      1000.0f
#define SLOT_BYTES   (GAINS_RECORD_BYTES + 64u)
#define REPLAY_BYTES 1024u

typedef struct {
    uint8_t slot[2][SLOT_BYTES];
    long budget; /* bytes left before the power cut; < 0 unlimited */
    int fail_read;
    uint8_t replay[REPLAY_BYTES];
} flash_t;

typedef struct {
    link_params_t lp;
    link_state_t ls;
    app_params_t ap;
    app_state_t app;
    app_out_t out;
    proto_params_t gs;
    proto_rx_state_t gsrx;
    proto_msg_t msg, rxmsg;
    replay_store_state_t rs;
    replay_store_params_t rsp;
    replay_storage_t rio;
    gains_storage_t gio;
    flash_t flash;
    uint64_t counter;
    uint32_t replay_pending; /* senders whose window is still to be noted (board_tick.c) */
    uint32_t tick;
    uint16_t raw[ENC_COUNT];
    int32_t seq;
    uint8_t named[32][GAINS_HASH_LEN]; /* hashes named by the ARM frames sent (ring) */
    unsigned n_named;
    uint8_t armed_on[GAINS_HASH_LEN]; /* the active hash when the rig armed */
    uint8_t last_frame[PROTO_WIRE_MAX];
    size_t last_frame_len;
    uint8_t wire[PROTO_WIRE_MAX];
    uint8_t config;       /* first input byte: bit 0 HIL input, bit 1 emulator ops, bit 2 link jobs (tick_jobs) */
    unsigned tick_budget; /* ticks left for this input (keeps an input under ~50 ms) */
    unsigned stall;       /* ticks the board does not drain the outbox (a stalled UART) */
} rig_t;

static rig_t R;

/* ---- storage ---- */
static int g_read(void *ctx, unsigned slot, uint32_t off, void *buf, uint32_t len)
{
    flash_t *f = ctx;
    if (f->fail_read || slot > 1 || off > SLOT_BYTES || len > SLOT_BYTES - off) return -1;
    memcpy(buf, f->slot[slot] + off, len);
    return 0;
}
static int g_erase(void *ctx, unsigned slot)
{
    flash_t *f = ctx;
    if (slot > 1) return -1;
    memset(f->slot[slot], 0xFF, SLOT_BYTES);
    return 0;
}
static int g_write(void *ctx, unsigned slot, uint32_t off, const void *buf, uint32_t len)
{
    flash_t *f = ctx;
    if (slot > 1 || off > SLOT_BYTES || len > SLOT_BYTES - off) return -1;
    const uint8_t *b = buf;
    for (uint32_t i = 0; i < len; i++) {
        if (f->budget == 0) return -1;
        if (f->budget > 0) f->budget--;
        f->slot[slot][off + i] &= b[i]; /* NOR flash: programming only clears bits */
    }
    return 0;
}
static int r_read(void *ctx, uint32_t off, void *buf, uint32_t len)
{
    flash_t *f = ctx;
    if (f->fail_read || off > REPLAY_BYTES || len > REPLAY_BYTES - off) return -1;
    memcpy(buf, f->replay + off, len);
    return 0;
}
static int r_erase(void *ctx)
{
    flash_t *f = ctx;
    memset(f->replay, 0xFF, REPLAY_BYTES);
    return 0;
}
static int r_write(void *ctx, uint32_t off, const void *buf, uint32_t len)
{
    flash_t *f = ctx;
    if (off > REPLAY_BYTES || len > REPLAY_BYTES - off) return -1;
    const uint8_t *b = buf;
    for (uint32_t i = 0; i < len; i++) f->replay[off + i] &= b[i];
    return 0;
}

/* ---- input reader ---- */
typedef struct {
    const uint8_t *p;
    size_t n;
} in_t;
static int more(const in_t *in) { return in->n > 0; }
static uint8_t u8(in_t *in)
{
    if (!in->n) return 0;
    in->n--;
    return *in->p++;
}
static uint16_t u16(in_t *in) { return (uint16_t)(u8(in) | (u8(in) << 8)); }
static uint32_t u32(in_t *in) { return (uint32_t)u16(in) | ((uint32_t)u16(in) << 16); }
static float f32(in_t *in)
{
    /* mostly plausible values, sometimes raw bit patterns (NaN, Inf, huge, denormal) */
    uint8_t mode = u8(in);
    if (mode < 200) return (float)(int8_t)u8(in) * 0.25f;
    uint32_t b = u32(in);
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

/* ---- the rig ---- */
static void boot(rig_t *r)
{
    link_init(&r->ls);
    r->lp.proto.rx_direction = PROTO_DIR_UP;
    r->lp.proto.key_valid = 1;
    for (unsigned i = 0; i < PROTO_KEY_BYTES; i++) r->lp.proto.key[i] = (uint8_t)(KEYB + 7 * i);
    r->lp.tick_hz = TICK_HZ;
    r->lp.status_period_ticks = 500;
    r->lp.emulator_ops = (r->config & 2) != 0;
    r->lp.hil_input = (r->config & 1) != 0;
    r->lp.tick_jobs = (r->config & 4) != 0;
    memcpy(r->lp.fw_version, "fuzz-rig", 8);
    app_params_default(&r->ap, TICK_HZ, &r->gio);
    (void)app_init(&r->app, &r->ap, NULL);
    uint64_t floor = 0;
    (void)replay_store_init(&r->rs, &r->rsp, &r->rio, &floor);
    for (uint32_t i = 0; i < PROTO_SENDERS; i++) link_set_replay_floor(&r->ls, r->rs.floors[i]);
    link_set_boot_id(&r->ls, replay_store_boot(&r->rs, &r->rio));
    r->replay_pending = 0;
}

static void reset(rig_t *r, uint8_t config)
{
    memset(r, 0, sizeof *r);
    r->config = config;
    memset(r->flash.slot, 0xFF, sizeof r->flash.slot);
    memset(r->flash.replay, 0xFF, sizeof r->flash.replay);
    r->flash.budget = -1;
    r->gio = (gains_storage_t){&r->flash, SLOT_BYTES, g_read, g_erase, g_write};
    r->rio = (replay_storage_t){&r->flash, REPLAY_BYTES, r_read, r_erase, r_write};
    r->rsp.persist_step = 1000;
    r->gs.rx_direction = PROTO_DIR_DOWN;
    r->gs.key_valid = 1;
    for (unsigned i = 0; i < PROTO_KEY_BYTES; i++) r->gs.key[i] = (uint8_t)(KEYB + 7 * i);
    proto_rx_init(&r->gsrx);
    r->counter = 1000;
    boot(r);
}

static void feed(rig_t *r, const uint8_t *b, size_t n)
{
    while (n) {
        size_t take = link_rx(&r->ls, &r->lp, &r->app, b, n);
        b += take;
        n -= take;
        if (n) break; /* inbox full: the board ring would drop the rest */
    }
}

static void send_signed(rig_t *r, const proto_msg_t *m)
{
    r->counter += 1 + (r->counter & 3);
    int n = proto_encode_frame(&r->gs, m, r->counter, r->wire, sizeof r->wire);
    if (n <= 0) return;
    memcpy(r->last_frame, r->wire, (size_t)n);
    r->last_frame_len = (size_t)n;
    feed(r, r->wire, (size_t)n);
}

/* Decode the outbox as the ground station (signed or not, every frame must decode); check acks. */
static void check_downlink(rig_t *r)
{
    const uint8_t *b;
    size_t n = link_tx_peek(&r->ls, &b), used = 0;
    while (n && proto_rx_step(&r->gsrx, &r->gs, b, n, &used, &r->rxmsg) == 1) {
        b += used;
        n -= used;
        if (r->rxmsg.channel == PROTO_CH_ACK && (r->rxmsg.u.ack.result < 0 || r->rxmsg.u.ack.result > 16))
            abort(); /* a result code out of the table */
    }
    link_tx_consume(&r->ls, link_tx_peek(&r->ls, &b));
}

static bool was_named(const rig_t *r, const uint8_t *h)
{
    unsigned n = r->n_named < 32 ? r->n_named : 32;
    for (unsigned i = 0; i < n; i++)
        if (memcmp(r->named[i], h, GAINS_HASH_LEN) == 0) return true;
    return false;
}

static void run_ticks(rig_t *r, in_t *in, unsigned n)
{
    uint8_t motion = u8(in);
    if (n > r->tick_budget) n = r->tick_budget;
    r->tick_budget -= n;
    for (unsigned k = 0; k < n; k++) {
        /* moving encoders: a slow sweep, fuzzer deltas, now and then a jump or a wrap */
        int d0 = 0, d1 = 0;
        switch (motion & 3) {
        case 0: break;
        case 1:
            d0 = (k & 7) < 4 ? 2 : -2;
            d1 = (k & 15) < 8 ? 1 : -1;
            break; /* zero-mean sweep */
        case 2:
            d0 = (int8_t)u8(in);
            d1 = (int8_t)u8(in);
            break;
        default:
            d0 = (int16_t)u16(in);
            d1 = (int16_t)u16(in);
            break;
        }
        r->raw[0] = (uint16_t)(r->raw[0] + d0);
        r->raw[1] = (uint16_t)(r->raw[1] + d1);
        (void)link_rx(&r->ls, &r->lp, &r->app, NULL, 0);
        app_in_t ai;
        memset(&ai, 0, sizeof ai);
        ai.tick = ++r->tick;
        ai.enc_raw_counts[0] = r->raw[0];
        ai.enc_raw_counts[1] = r->raw[1];
        ai.missed_ticks = (motion & 0x80) && (k % 97 == 5) ? (uint32_t)(motion & 0x1F) : 0;
        link_fill_in(&r->ls, &ai);
        /* the ARM requests of this tick, as the link decoded them */
        const uint8_t *arms[APP_MAX_CMDS_PER_TICK];
        unsigned n_arms = 0;
        for (uint16_t i = 0; i < ai.n_cmds; i++)
            if (ai.cmds[i].kind == APP_CMD_ARM) arms[n_arms++] = ai.cmds[i].arg.arm_hash;
        uint8_t release_named[GAINS_HASH_LEN]; /* the set a pending arm on release named */
        memcpy(release_named, r->app.release_hash, GAINS_HASH_LEN);
        const safety_mode_t before = r->app.safety.mode;
        (void)app_step(&r->app, &r->ap, &ai, &r->out);
        link_tx(&r->ls, &r->lp, &r->app, &r->ap, &r->out, ai.tick, (uint64_t)ai.tick * 1000u);
        if (r->lp.hil_input) {
            aeroctl_msgs_hil_sensor_t hs;
            if (link_take_hil_sensor(&r->ls, &hs)) (void)link_tx_hil_actuator(&r->ls, &r->lp, hs.tick, r->out.pulse_us);
        }
        if (r->stall)
            r->stall--;
        else
            check_downlink(r);
        (void)link_counters(&r->ls);
        (void)link_rx_counters(&r->ls);
        r->replay_pending |= link_take_replay_advanced(&r->ls);
        for (uint32_t m = r->replay_pending, i = 0; m != 0u; m >>= 1, i++) {
            if (!(m & 1u)) continue;
            (void)replay_store_note(&r->rs, &r->rsp, &r->rio, link_replay_windows(&r->ls)[i],
                                    r->app.safety.mode != SAFETY_DISARMED);
            if (!r->rs.deferring) r->replay_pending &= ~(1u << i);
        }
        /* invariants */
        const float lim_us = r->ap.servo.pulse_neutral_us +
            r->ap.servo.travel_rad * (180.0f / 3.14159265f) * r->ap.servo.pulse_us_per_deg + 1.0f;
        const float low_us = 2.0f * r->ap.servo.pulse_neutral_us - lim_us;
        if (!(r->out.pulse_us <= lim_us && r->out.pulse_us >= low_us)) abort();
        if (r->app.safety.mode == SAFETY_ARMED) {
            /* armed only on a validated set that an ARM of this tick named (and that a signed
             * ARM frame carried), and the set never changes while armed */
            const gains_set_t *g = gains_active(&r->app.gains);
            if (g->n_entries < 1) abort();
            if (before != SAFETY_ARMED) {
                bool ok = false;
                for (unsigned i = 0; i < n_arms; i++)
                    if (memcmp(arms[i], g->hash, GAINS_HASH_LEN) == 0) ok = true;
                if (n_arms == 0 && r->app.release == APP_RELEASE_ARMED &&
                    memcmp(release_named, g->hash, GAINS_HASH_LEN) == 0)
                    ok = true;
                if (!ok || !was_named(r, g->hash)) abort();
                memcpy(r->armed_on, g->hash, GAINS_HASH_LEN);
            } else if (memcmp(r->armed_on, g->hash, GAINS_HASH_LEN) != 0) {
                abort();
            }
        }
        int code;
        if (link_test_end(&r->ls, &code)) {
            if (r->app.safety.mode == SAFETY_ARMED) abort();
            boot(r); /* the emulator exits; the next input boots it again */
        }
    }
}

static void base_entry(aeroctl_msgs_gain_entry_t *e, int16_t index, int16_t count, uint8_t hash_byte)
{
    /* design speed lo + 5, as the midpoint of the 10 m/s interval */
    wire_entry_fill(e, "fuzz", hash_byte, index, count, 10.0f * (float)index, 10.0f * (float)index + 10.0f, TICK_HZ);
}

static void op_gain_entry(rig_t *r, in_t *in)
{
    proto_msg_t *m = &r->msg;
    memset(m, 0, sizeof *m);
    m->channel = PROTO_CH_GAIN_ENTRY;
    uint8_t sel = u8(in);
    aeroctl_msgs_gain_entry_t *e = &m->u.gain_entry;
    base_entry(e, (int16_t)(sel & 3), (int16_t)(1 + ((sel >> 2) & 3)), (uint8_t)(0x50 + ((sel >> 4) & 3)));
    int edits = (sel >> 6) ? u8(in) & 7 : 0;
    for (int k = 0; k < edits; k++) {
        uint8_t what = u8(in);
        switch (what & 7) {
        case 0: e->Phi[u8(in) % 256] = f32(in); break;
        case 1: e->L[u8(in) % 32] = f32(in); break;
        case 2: e->K[u8(in) % 16] = f32(in); break;
        case 3: e->n_states = (int8_t)u8(in); break;
        case 4: e->airspeed_hi_m_s = f32(in); break;
        case 5:
            e->x_frac_bits = (int8_t)(u8(in) % 40);
            e->y_frac_bits = (int8_t)(u8(in) % 40);
            break;
        case 6:
            e->entry_count = (int16_t)(int8_t)u8(in);
            e->entry_index = (int16_t)(int8_t)u8(in);
            break;
        default: e->C[u8(in) % 32] = f32(in); break;
        }
    }
    e->seq = (sel >> 6) == 3 && r->seq > 0 ? r->seq : ++r->seq; /* a retry now and then */
    proto_gain_entry_digest(e, e->digest);
    if (sel & 0x80 && u8(in) < 16) e->digest[0] ^= 1; /* a wrong digest now and then */
    send_signed(r, m);
}

static void op_command(rig_t *r, in_t *in)
{
    proto_msg_t *m = &r->msg;
    memset(m, 0, sizeof *m);
    m->channel = PROTO_CH_COMMAND;
    aeroctl_msgs_command_t *c = &m->u.command;
    uint8_t opb = u8(in);
    c->op = (int8_t)(opb % 14);
    c->seq = (opb & 0x80) && r->seq > 0 ? r->seq : ++r->seq; /* retries */
    c->airspeed_m_s = (opb & 0x40) ? f32(in) : 15.0f;
    c->excite_kind = (int8_t)(u8(in) % 6);
    c->excite_amplitude_rad = f32(in) * 0.01f;
    c->excite_f0_hz = f32(in);
    c->excite_f1_hz = f32(in);
    c->excite_duration_s = f32(in);
    c->telemetry_decimation = (int32_t)(int16_t)u16(in);
    c->entry_index = (int16_t)(int8_t)u8(in);
    const uint8_t *active = gains_active(&r->app.gains)->hash;
    if (u8(in) < 200)
        memcpy(c->expect_gain_set_hash, active, GAINS_HASH_LEN);
    else
        memset(c->expect_gain_set_hash, 0x50 + (u8(in) & 3), GAINS_HASH_LEN);
    if (c->op == AEROCTL_MSGS_COMMAND_T_OP_ARM || c->op == AEROCTL_MSGS_COMMAND_T_OP_ARM_ON_RELEASE)
        memcpy(r->named[r->n_named++ % 32], c->expect_gain_set_hash, GAINS_HASH_LEN);
    send_signed(r, m);
}

enum {
    OP_RAW,
    OP_CMD,
    OP_ENTRY,
    OP_TICKS,
    OP_HEARTBEAT,
    OP_REPLAY,
    OP_REBOOT,
    OP_CORRUPT,
    OP_POWER_CUT,
    OP_READ_FAIL,
    OP_STATUS_FLOOD,
    OP_HIL,
    OP_STALL,
    OP_COUNT
};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    rig_t *r = &R;
    in_t in = {data, size};
    reset(r, u8(&in));
    r->tick_budget = 4000;
    int steps = 0;
    while (more(&in) && steps++ < 128) {
        switch (u8(&in) % OP_COUNT) {
        case OP_RAW: {
            uint8_t n = u8(&in);
            uint8_t buf[256];
            size_t k = 0;
            while (k < n && more(&in)) buf[k++] = u8(&in);
            feed(r, buf, k);
            break;
        }
        case OP_CMD: op_command(r, &in); break;
        case OP_ENTRY: op_gain_entry(r, &in); break;
        case OP_TICKS: run_ticks(r, &in, 1u + u8(&in)); break;
        case OP_HEARTBEAT: {
            proto_msg_t *m = &r->msg;
            memset(m, 0, sizeof *m);
            m->channel = PROTO_CH_GS_HEARTBEAT;
            m->u.gs_heartbeat.seq = ++r->seq;
            /* echoing this boot's id (the firmware's time), or naming another boot */
            uint8_t b = u8(&in);
            m->u.gs_heartbeat.boot_id = (int32_t)(b & 0x80u ? b & 0x7Fu : link_boot_id(&r->ls));
            send_signed(r, m);
            break;
        }
        case OP_REPLAY:
            if (r->last_frame_len) feed(r, r->last_frame, r->last_frame_len);
            break;
        case OP_REBOOT:
            r->flash.fail_read = 0;
            r->flash.budget = -1;
            boot(r);
            break;
        case OP_CORRUPT: {
            uint8_t where = u8(&in);
            uint16_t off = u16(&in);
            uint8_t x = u8(&in);
            if (where & 1)
                r->flash.replay[off % REPLAY_BYTES] ^= x;
            else
                r->flash.slot[(where >> 1) & 1][off % SLOT_BYTES] ^= x;
            break;
        }
        case OP_POWER_CUT: r->flash.budget = (long)u16(&in) * 4; break;
        case OP_READ_FAIL: r->flash.fail_read = u8(&in) & 1; break;
        case OP_HIL: { /* unsigned by design: only a HIL board takes it */
            proto_msg_t *m = &r->msg;
            memset(m, 0, sizeof *m);
            m->channel = PROTO_CH_HIL_SENSOR;
            m->u.hil_sensor.tick = (int64_t)r->tick;
            m->u.hil_sensor.enc_raw_counts[0] = (int16_t)u16(&in);
            m->u.hil_sensor.enc_raw_counts[1] = (int16_t)u16(&in);
            int n = proto_encode_frame(&r->gs, m, 0, r->wire, sizeof r->wire);
            if (n > 0) feed(r, r->wire, (size_t)n);
            break;
        }
        case OP_STALL: r->stall = u8(&in); break;
        default: { /* a burst of status requests and junk: the link must keep answering */
            uint8_t n = u8(&in) & 15;
            for (uint8_t k = 0; k < n; k++) {
                proto_msg_t *m = &r->msg;
                memset(m, 0, sizeof *m);
                m->channel = PROTO_CH_COMMAND;
                m->u.command.op = AEROCTL_MSGS_COMMAND_T_OP_STATUS;
                m->u.command.seq = ++r->seq;
                send_signed(r, m);
            }
            break;
        }
        }
    }
    /* always end with some ticks so the queued requests run */
    in_t tail = {NULL, 0};
    r->tick_budget += 3;
    run_ticks(r, &tail, 3);
    return 0;
}

#ifdef FUZZ_RIG_MAIN
/* A plain driver (no libFuzzer) for looking at what a seed does:
 * cc -DFUZZ_RIG_MAIN ... && ./a.out FILE... prints the end state per file. */
#include <stdio.h>
int main(int argc, char **argv)
{
    static uint8_t buf[1 << 16];
    for (int i = 1; i < argc; i++) {
        FILE *f = fopen(argv[i], "rb");
        if (!f) return 2;
        size_t n = fread(buf, 1, sizeof buf, f);
        fclose(f);
        LLVMFuzzerTestOneInput(buf, n);
        const gains_set_t *g = gains_active(&R.app.gains);
        printf("%s: mode %s trip %s entries %u hash %02x tick %u armed-ticks? save_seq %u floor %llu\n", argv[i],
               safety_mode_names[R.app.safety.mode], safety_trip_names[R.app.safety.trip], g->n_entries, g->hash[0],
               R.tick, R.app.gains.save_seq, (unsigned long long)R.rs.floor);
    }
    return 0;
}
#endif
