/* Replay store tests: floors across reboots, torn and corrupt records, wrap only while disarmed, storage errors, the link's boot floor. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <cmocka.h>

#include "link.h"
#include "replay_store.h"

#define REGION 64u /* four records: small, so the tests reach a full region quickly */
#define STEP   5000000u
#define T0     1765600000000000ull /* a tool counter: microseconds since 1970 */

/* A fake flash region: erased = 0xFF, writes only over erased bytes, a power cut after
 * `budget` written bytes, and injectable failures. */
typedef struct {
    uint8_t mem[REGION];
    uint32_t bytes;                        /* region_bytes reported */
    long budget;                           /* < 0: unlimited; else bytes until the "power cut" */
    int fail_read, fail_write, fail_erase; /* > 0: the next n calls fail */
    uint32_t n_write, n_erase, not_erased;
} fake_t;

static fake_t F;

static int f_read(void *ctx, uint32_t off, void *buf, uint32_t len)
{
    fake_t *f = ctx;
    if (f->fail_read > 0) {
        f->fail_read--;
        return -1;
    }
    if (off > f->bytes || len > f->bytes - off) return -1;
    memcpy(buf, f->mem + off, len);
    return 0;
}

static int f_erase(void *ctx)
{
    fake_t *f = ctx;
    if (f->fail_erase > 0) {
        f->fail_erase--;
        return -1;
    }
    memset(f->mem, 0xFF, sizeof f->mem);
    f->n_erase++;
    return 0;
}

static int f_write(void *ctx, uint32_t off, const void *buf, uint32_t len)
{
    fake_t *f = ctx;
    if (f->fail_write > 0) {
        f->fail_write--;
        return -1;
    }
    if (off > f->bytes || len > f->bytes - off) return -1;
    for (uint32_t i = 0; i < len; i++)
        if (f->mem[off + i] != 0xFF) {
            f->not_erased++;
            return -2;
        }
    uint32_t n = len;
    if (f->budget >= 0 && (long)n > f->budget) n = (uint32_t)f->budget;
    memcpy(f->mem + off, buf, n);
    if (f->budget >= 0) f->budget -= (long)n;
    f->n_write++;
    return n == len ? 0 : -3; /* a cut write: the "process" stops here in a real power loss */
}

static replay_storage_t IO;
static const replay_store_params_t P = {STEP};

static int setup(void **state)
{
    (void)state;
    memset(&F, 0, sizeof F);
    memset(F.mem, 0xFF, sizeof F.mem);
    F.bytes = REGION;
    F.budget = -1;
    IO = (replay_storage_t){.ctx = &F, .region_bytes = REGION, .read = f_read, .erase = f_erase, .write = f_write};
    return 0;
}

/* A reboot: a fresh state scanned from the region; returns the floor. */
static uint64_t boot(replay_store_state_t *st)
{
    uint64_t floor = 12345;
    assert_int_equal(replay_store_init(st, &P, &IO, &floor), 0);
    assert_int_equal(floor, st->floor);
    return floor;
}

static void test_empty_region_gives_floor_zero(void **state)
{
    (void)state;
    replay_store_state_t st;
    assert_int_equal(boot(&st), 0);
    assert_int_equal(st.next_offset, 0);
    assert_int_equal(st.valid_records, 0);
    assert_int_equal(st.skipped_records, 0);
    /* nothing accepted yet: nothing written */
    assert_int_equal(replay_store_note(&st, &P, &IO, 0, false), 0);
    assert_int_equal(F.n_write, 0);
}

static void test_first_accepted_counter_is_written_at_once_and_floors_increase(void **state)
{
    (void)state;
    replay_store_state_t st;
    boot(&st);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    assert_int_equal(st.writes, 1);
    assert_int_equal(boot(&st), T0);
    /* armed: no flash program at all (a 64-400 us stall loses link bytes), the record waits */
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + STEP, true), 0);
    assert_int_equal(st.writes, 0);
    assert_int_equal(st.deferrals, 1);
    assert_int_equal(boot(&st), T0);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 3 * STEP, false), 0);
    assert_int_equal(st.writes, 1);
    assert_int_equal(boot(&st), T0 + 3 * STEP);
    assert_int_equal(st.valid_records, 2);
    assert_int_equal(st.next_offset, 32);
    assert_int_equal(F.not_erased, 0);
}

static void test_persist_step_is_respected(void **state)
{
    (void)state;
    replay_store_state_t st;
    boot(&st);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    for (uint64_t c = T0 + 1; c < T0 + STEP; c += STEP / 10) {
        assert_int_equal(replay_store_note(&st, &P, &IO, c, false), 0);
        assert_int_equal(replay_store_note(&st, &P, &IO, c, false), 0); /* once per tick, same counter */
    }
    assert_int_equal(F.n_write, 1);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + STEP - 1, false), 0);
    assert_int_equal(F.n_write, 1);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + STEP, false), 0);
    assert_int_equal(F.n_write, 2);
    assert_int_equal(st.floor, T0 + STEP);
    /* a counter below the floor (cannot come from the link after the boot floor) writes nothing */
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    assert_int_equal(F.n_write, 2);
}

static void test_write_cut_at_every_byte_keeps_the_previous_floor(void **state)
{
    for (long cut = 0; cut <= (long)REPLAY_STORE_RECORD_BYTES; cut++) {
        setup(state);
        replay_store_state_t st;
        boot(&st);
        assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
        F.budget = cut;
        int rc = replay_store_note(&st, &P, &IO, T0 + STEP, false);
        F.budget = -1;
        /* power is back: reboot from what the region holds */
        uint64_t floor = boot(&st);
        if (cut < (long)REPLAY_STORE_RECORD_BYTES) {
            assert_int_equal(rc, REPLAY_STORE_ERR_WRITE);
            assert_int_equal(floor, T0);
            assert_int_equal(st.skipped_records, cut > 0 ? 1 : 0);
            assert_int_equal(st.next_offset, cut > 0 ? 32 : 16);
        } else {
            assert_int_equal(rc, 0);
            assert_int_equal(floor, T0 + STEP);
        }
        /* the log goes on after the torn slot, never over it */
        assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 2 * STEP, false), 0);
        assert_int_equal(boot(&st), T0 + 2 * STEP);
        assert_int_equal(F.not_erased, 0);
    }
}

static void test_corrupt_crc_is_ignored(void **state)
{
    (void)state;
    replay_store_state_t st;
    boot(&st);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 7 * STEP, false), 0);
    F.mem[16 + 9] ^= 0x04; /* a bit of the newer record's counter */
    assert_int_equal(boot(&st), T0);
    assert_int_equal(st.skipped_records, 1);
    assert_int_equal(st.valid_records, 1);
    /* a forged record with a huge counter (the largest of the last sender id: a counter's top
     * byte names its sender, ids above 14 have no window, 15 is the boot counter's) but a
     * wrong CRC is not trusted */
    const uint64_t HUGE = (UINT64_C(14) << 56) | ((UINT64_C(1) << 56) - 2u);
    uint8_t rec[REPLAY_STORE_RECORD_BYTES];
    replay_store_encode(HUGE, rec);
    rec[15] ^= 1;
    memcpy(F.mem + 32, rec, sizeof rec);
    assert_int_equal(boot(&st), T0);
    assert_int_equal(st.skipped_records, 2);
    /* and a wrong magic with a right CRC of its bytes */
    replay_store_encode(HUGE, rec);
    memset(F.mem + 48, 0xFF, 16);
    memcpy(F.mem + 48, rec, sizeof rec);
    assert_int_equal(boot(&st), HUGE); /* the control: a valid record does count */
    F.mem[48] ^= 0x10;
    assert_int_equal(boot(&st), T0);
}

/* An erased region, booted, then filled with four records T0 .. T0 + 3 STEP. */
static void fill_region(replay_store_state_t *st)
{
    memset(F.mem, 0xFF, sizeof F.mem);
    F.n_erase = 0;
    boot(st);
    for (unsigned i = 0; i < REGION / REPLAY_STORE_RECORD_BYTES; i++)
        assert_int_equal(replay_store_note(st, &P, &IO, T0 + i * STEP, false), 0);
    assert_int_equal(st->next_offset, REGION);
    assert_int_equal(F.n_erase, 0);
}

static void test_full_region_while_disarmed_is_erased_and_the_floor_rewritten(void **state)
{
    (void)state;
    replay_store_state_t st;
    fill_region(&st);
    uint64_t c = T0 + 4 * STEP;
    assert_int_equal(replay_store_note(&st, &P, &IO, c, false), 0);
    assert_int_equal(st.erases, 1);
    assert_int_equal(F.n_erase, 1);
    assert_int_equal(st.next_offset, 16);
    assert_int_equal(boot(&st), c);
    assert_int_equal(st.valid_records, 1);
    /* and it keeps appending */
    assert_int_equal(replay_store_note(&st, &P, &IO, c + STEP, false), 0);
    assert_int_equal(boot(&st), c + STEP);
    assert_int_equal(F.not_erased, 0);
}

static void test_full_region_while_armed_defers_without_erasing(void **state)
{
    (void)state;
    replay_store_state_t st;
    fill_region(&st);
    uint64_t last = T0 + 3 * STEP;
    for (unsigned k = 4; k < 40; k++) assert_int_equal(replay_store_note(&st, &P, &IO, T0 + k * STEP, true), 0);
    assert_int_equal(F.n_erase, 0);
    assert_int_equal(st.erases, 0);
    assert_int_equal(st.deferrals, 1); /* one spell */
    assert_int_equal(st.writes, 4);
    replay_store_state_t again;
    assert_int_equal(boot(&again), last); /* storage still holds the last floor written */
    /* disarmed: the next note erases and writes the newest counter */
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 40 * STEP, false), 0);
    assert_int_equal(F.n_erase, 1);
    assert_int_equal(boot(&again), T0 + 40 * STEP);
    /* the same state, full again after the wrap: a second armed spell counts again */
    for (unsigned k = 41; k < 44; k++) assert_int_equal(replay_store_note(&st, &P, &IO, T0 + k * STEP, false), 0);
    assert_int_equal(st.next_offset, REGION);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 50 * STEP, true), 0);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 51 * STEP, true), 0);
    assert_int_equal(st.deferrals, 2);
    assert_int_equal(F.n_erase, 1);
    assert_int_equal(F.not_erased, 0);
}

static void test_storage_errors_are_counted_and_never_fatal(void **state)
{
    (void)state;
    replay_store_state_t st;
    /* read error at boot: reported, floor of what was read, and no write over unread slots */
    boot(&st);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    F.fail_read = 1;
    uint64_t floor = 99;
    assert_int_equal(replay_store_init(&st, &P, &IO, &floor), REPLAY_STORE_ERR_READ);
    assert_int_equal(floor, 0);
    assert_int_equal(st.errors, 1);
    assert_int_equal(st.last_error, REPLAY_STORE_ERR_READ);
    assert_int_equal(st.next_offset, REGION);
    /* -> full: the next due note (disarmed) erases and rewrites */
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + STEP, false), 0);
    assert_int_equal(boot(&st), T0 + STEP);

    /* write error: counted, not retried until the counter moved another step */
    F.fail_write = 1;
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 2 * STEP, false), REPLAY_STORE_ERR_WRITE);
    assert_int_equal(st.errors, 1);
    uint32_t writes = F.n_write;
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 2 * STEP + 1, false), 0);
    assert_int_equal(F.n_write, writes);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 3 * STEP, false), 0);
    assert_int_equal(F.n_write, writes + 1);
    assert_int_equal(st.floor, T0 + 3 * STEP);

    /* erase error on a full region: counted, retried one step later */
    fill_region(&st);
    F.fail_erase = 1;
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 10 * STEP, false), REPLAY_STORE_ERR_ERASE);
    assert_int_equal(st.errors, 1);
    assert_int_equal(st.last_error, REPLAY_STORE_ERR_ERASE);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 10 * STEP + 1, false), 0);
    assert_int_equal(F.n_erase, 0);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 11 * STEP, false), 0);
    assert_int_equal(F.n_erase, 1);
    assert_int_equal(boot(&st), T0 + 11 * STEP);

    /* a record that reads back different (bad flash) is an error, the slot is not reused */
    boot(&st);
    uint32_t off = st.next_offset;
    F.fail_read = 1; /* the read-back */
    assert_int_equal(replay_store_note(&st, &P, &IO, T0 + 12 * STEP, false), REPLAY_STORE_ERR_WRITE);
    assert_int_equal(st.next_offset, off + 16);

    /* bad arguments */
    uint64_t fl = 7;
    replay_storage_t tiny = IO;
    tiny.region_bytes = 15;
    assert_int_equal(replay_store_init(&st, &P, &tiny, &fl), REPLAY_STORE_ERR_ARG);
    assert_int_equal(fl, 0);
    assert_int_equal(replay_store_note(&st, &P, &tiny, T0 + 20 * STEP, false), REPLAY_STORE_ERR_ARG);
    assert_int_equal(F.not_erased, 0);
}

static void test_record_layout_is_magic_counter_crc32c(void **state)
{
    (void)state;
    uint8_t rec[REPLAY_STORE_RECORD_BYTES];
    replay_store_encode(0x0102030405060708ull, rec);
    static const uint8_t head[12] = {0x52, 0x4C, 0x50, 0x31, 8, 7, 6, 5, 4, 3, 2, 1};
    assert_memory_equal(rec, head, sizeof head);
    /* CRC-32C of those 12 bytes, computed independently (bitwise, reflected 0x82F63B78) */
    uint32_t crc = 0xFFFFFFFFu;
    for (unsigned i = 0; i < 12; i++) {
        crc ^= head[i];
        for (int b = 0; b < 8; b++) crc = (crc >> 1) ^ (0x82F63B78u & (0u - (crc & 1u)));
    }
    crc ^= 0xFFFFFFFFu;
    uint32_t got = (uint32_t)rec[12] | (uint32_t)rec[13] << 8 | (uint32_t)rec[14] << 16 | (uint32_t)rec[15] << 24;
    assert_int_equal(got, crc);
}

/* The boot hook: a frame recorded before a "reboot" is refused after it once the stored floor
 * is the link's, and is accepted when the link starts from 0 (the RAM-only behaviour). */
static const uint8_t KEY[32] = {9, 8, 7, 6,  5,  4,  3,  2,  1,  0,  1,  2,  3,  4,  5,  6,
                                7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22};
static link_state_t LS;
static app_state_t APP;
static uint8_t WIRE[PROTO_WIRE_MAX];

static size_t signed_status(uint64_t counter, int32_t seq)
{
    proto_params_t gs;
    memset(&gs, 0, sizeof gs);
    gs.rx_direction = PROTO_DIR_DOWN;
    gs.key_valid = 1;
    memcpy(gs.key, KEY, sizeof KEY);
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_COMMAND;
    m.u.command.op = AEROCTL_MSGS_COMMAND_T_OP_STATUS;
    m.u.command.seq = seq;
    int n = proto_encode_frame(&gs, &m, counter, WIRE, sizeof WIRE);
    assert_true(n > 0);
    return (size_t)n;
}

/* The bridge's first heartbeat of a boot (sender 1, echoing boot id 1): the link's time, so
 * it takes the tools' frames (link.h, "The firmware's time"). Counted in frames_ok. */
static void give_time(link_params_t *lp, uint64_t t_us)
{
    static uint8_t hb_wire[PROTO_WIRE_MAX];
    proto_params_t gs;
    memset(&gs, 0, sizeof gs);
    gs.rx_direction = PROTO_DIR_DOWN;
    gs.key_valid = 1;
    memcpy(gs.key, KEY, sizeof KEY);
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GS_HEARTBEAT;
    m.u.gs_heartbeat.boot_id = (int32_t)link_boot_id(&LS);
    int n = proto_encode_frame(&gs, &m, (UINT64_C(1) << 56) | t_us, hb_wire, sizeof hb_wire);
    assert_true(n > 0);
    assert_int_equal(link_rx(&LS, lp, &APP, hb_wire, (size_t)n), (size_t)n);
    assert_true(link_time_known(&LS));
    LS.n_cmds = 0;
    LS.n_req = 0;
}

/* Boot a link with `floor`, feed the recorded frame; returns the replay errors counted. */
static uint32_t replay_after_boot(uint64_t floor, size_t n, link_params_t *lp)
{
    link_init(&LS);
    link_set_replay_floor(&LS, floor);
    assert_int_equal(link_replay_counter(&LS), floor);
    give_time(lp, T0 + 2u * STEP);
    assert_int_equal(link_rx(&LS, lp, &APP, WIRE, n), n);
    return link_rx_counters(&LS)->err[PROTO_ERR_REPLAY];
}

static void test_stored_floor_makes_the_link_refuse_a_recorded_frame_after_reboot(void **state)
{
    (void)state;
    link_params_t lp;
    memset(&lp, 0, sizeof lp);
    lp.proto.rx_direction = PROTO_DIR_UP;
    lp.proto.key_valid = 1;
    memcpy(lp.proto.key, KEY, sizeof KEY);
    lp.tick_hz = 1000.0f;
    memset(&APP, 0, sizeof APP);

    /* before the reboot: the frame is accepted, the store notes its counter */
    replay_store_state_t st;
    boot(&st);
    size_t n = signed_status(T0, 1);
    link_init(&LS);
    give_time(&lp, T0);
    assert_int_equal(link_rx(&LS, &lp, &APP, WIRE, n), n);
    assert_int_equal(link_rx_counters(&LS)->frames_ok, 2);
    assert_int_equal(link_replay_windows(&LS)[0], T0);
    assert_int_equal(replay_store_note(&st, &P, &IO, link_replay_windows(&LS)[0], false), 0);

    /* reboot with the store: refused as a replay */
    assert_int_equal(replay_after_boot(boot(&st), n, &lp), 1);
    assert_int_equal(link_rx_counters(&LS)->frames_ok, 1); /* the heartbeat */
    /* reboot without it (RAM-only floor 0): accepted again, the hole this store closes */
    assert_int_equal(replay_after_boot(0, n, &lp), 0);
    assert_int_equal(link_rx_counters(&LS)->frames_ok, 2);
    /* a freshly signed frame is accepted after the reboot with the store */
    size_t m = signed_status(T0 + 1, 2);
    link_init(&LS);
    link_set_replay_floor(&LS, boot(&st));
    give_time(&lp, T0 + 1u);
    assert_int_equal(link_rx(&LS, &lp, &APP, WIRE, m), m);
    assert_int_equal(link_rx_counters(&LS)->frames_ok, 2);
    /* the floor never goes down */
    link_set_replay_floor(&LS, 5);
    assert_int_equal(link_replay_windows(&LS)[0], T0 + 1);
}

/* A floor per sender (the counter's top byte). With one floor, a reboot
 * restored only the largest counter's sender: every other sender's recorded frames were
 * accepted again. A wrap keeps every sender's floor. */
static void test_each_sender_keeps_its_own_floor_across_reboots_and_wraps(void **state)
{
    (void)state;
    const uint64_t A = T0, B = (UINT64_C(2) << 56) | (T0 + 3 * STEP);
    replay_store_state_t st;
    (void)boot(&st);
    assert_int_equal(replay_store_note(&st, &P, &IO, A, false), 0);
    assert_int_equal(replay_store_note(&st, &P, &IO, B, false), 0);
    (void)boot(&st);
    assert_true(st.floors[0] == A && st.floors[2] == B);
    /* four records fill the region: sender 0 advances until it wraps */
    for (uint64_t k = 1; k <= 4; k++) assert_int_equal(replay_store_note(&st, &P, &IO, A + k * STEP, false), 0);
    assert_int_equal(st.erases, 1);
    (void)boot(&st);
    assert_true(st.floors[0] == A + 4 * STEP);
    assert_true(st.floors[2] == B); /* rewritten by the wrap */
    /* the link's windows start at them: an old frame of either sender is a replay */
    static link_state_t ls;
    link_init(&ls);
    for (unsigned i = 0; i < REPLAY_STORE_SENDERS; i++) link_set_replay_floor(&ls, st.floors[i]);
    assert_true(link_replay_windows(&ls)[0] == A + 4 * STEP && link_replay_windows(&ls)[2] == B);
}

/* Each boot gets an id no earlier boot had: the stored boot counter + 1, written at once. It
 * is no sender's floor, survives a wrap (and the wrap keeps the senders' floors), and a failed
 * write is counted (the next boot may repeat the id). Without it the firmware had no number an
 * old frame cannot carry, and took its time from a replayed one. */
static void test_each_boot_gets_a_new_id_kept_across_wraps(void **state)
{
    (void)state;
    replay_store_state_t st;
    for (uint32_t want = 1; want <= 2; want++) {
        assert_int_equal(boot(&st), 0);
        assert_int_equal(replay_store_boot(&st, &IO), want);
        assert_int_equal(st.boot_id, want);
        assert_int_equal(st.writes, 1);
    }
    /* a failed write: counted, the id still new this boot, repeated by the next */
    assert_int_equal(boot(&st), 0);
    F.fail_write = 1;
    assert_int_equal(replay_store_boot(&st, &IO), 3);
    assert_int_equal(st.errors, 1);
    assert_int_equal(st.last_error, REPLAY_STORE_ERR_WRITE);
    assert_int_equal(boot(&st), 0);
    assert_int_equal(replay_store_boot(&st, &IO), 3);
    assert_int_equal(replay_store_note(&st, &P, &IO, T0, false), 0);
    /* the boot records are not a floor; the region (4 records) is full: this boot wraps,
     * keeping sender 0's floor and the boot counter */
    assert_int_equal(boot(&st), T0);
    assert_int_equal(st.erases, 0);
    assert_int_equal(replay_store_boot(&st, &IO), 4);
    assert_int_equal(st.erases, 1);
    assert_int_equal(boot(&st), T0);
    assert_int_equal(replay_store_boot(&st, &IO), 5);
    assert_int_equal(boot(&st), T0);
    assert_int_equal(replay_store_boot(&st, &IO), 6);
    /* no storage: id 1 */
    assert_int_equal(replay_store_boot(NULL, &IO), 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_empty_region_gives_floor_zero, setup),
        cmocka_unit_test_setup(test_first_accepted_counter_is_written_at_once_and_floors_increase, setup),
        cmocka_unit_test_setup(test_persist_step_is_respected, setup),
        cmocka_unit_test_setup(test_write_cut_at_every_byte_keeps_the_previous_floor, setup),
        cmocka_unit_test_setup(test_each_sender_keeps_its_own_floor_across_reboots_and_wraps, setup),
        cmocka_unit_test_setup(test_corrupt_crc_is_ignored, setup),
        cmocka_unit_test_setup(test_each_boot_gets_a_new_id_kept_across_wraps, setup),
        cmocka_unit_test_setup(test_full_region_while_disarmed_is_erased_and_the_floor_rewritten, setup),
        cmocka_unit_test_setup(test_full_region_while_armed_defers_without_erasing, setup),
        cmocka_unit_test_setup(test_storage_errors_are_counted_and_never_fatal, setup),
        cmocka_unit_test(test_record_layout_is_magic_counter_crc32c),
        cmocka_unit_test_setup(test_stored_floor_makes_the_link_refuse_a_recorded_frame_after_reboot, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
