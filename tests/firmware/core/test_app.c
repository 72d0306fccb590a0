/* Whole-tick tests through app_step: boot, arming, trips, commands, gains upload, telemetry. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "app.h"
#include "core_test_util.h"
#include "rig_fixture.h"

static app_state_t A;
static app_params_t P;
static app_out_t O;
static gains_set_t S;
static tu_flash_t F;
static gains_storage_t IO;
static uint32_t tick;
static uint16_t last_h, last_a;

static void boot(const gains_set_t *builtin)
{
    IO = tu_storage(&F);
    app_params_default(&P, 1000.0f, &IO);
    P.telemetry_decimation = 1;
    tick = 0;
    last_h = last_a = 0;
    app_init(&A, &P, builtin);
}

static void step_cmds(const app_cmd_t *c, uint16_t n, uint16_t h, uint16_t a)
{
    last_h = h;
    last_a = a;
    app_in_t in = {tick++, {h, a}, false, c, n};
    app_step(&A, &P, &in, &O);
}

static app_ack_t cmd(app_cmd_kind_t k)
{
    app_cmd_t c = {.kind = k, .seq = 42};
    if (k == APP_CMD_ARM || k == APP_CMD_ARM_ON_RELEASE)
        memcpy(c.arg.arm_hash, gains_active(&A.gains)->hash, GAINS_HASH_LEN);
    step_cmds(&c, 1, last_h, last_a);
    assert_int_equal(O.n_acks, 1);
    assert_int_equal(O.acks[0].seq, 42);
    return O.acks[0];
}

static app_ack_t airspeed(float v)
{
    app_cmd_t c = {.kind = APP_CMD_SET_AIRSPEED, .seq = 7, .arg.airspeed_m_s = v};
    step_cmds(&c, 1, last_h, last_a);
    return O.acks[0];
}

static void idle(int n)
{
    for (int k = 0; k < n; k++) step_cmds(NULL, 0, last_h, last_a);
}

static void test_boots_disarmed_at_neutral_pulse_without_gains(void **st)
{
    (void)st;
    boot(NULL);
    idle(1);
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    assert_float_equal(O.pulse_us, 1500.0f, 1e-4f);
    assert_true(O.tlm.status_bits & (1u << APP_STATUS_NO_GAINS));
    app_ack_t a = cmd(APP_CMD_ARM);
    assert_false(a.ok);
    assert_int_equal(a.reason, APP_NACK_ARM_REFUSED);
    assert_int_equal(a.detail, SAFETY_REFUSE_NO_GAINS);
}

static void test_arm_with_builtin_gains_and_covered_airspeed(void **st)
{
    (void)st;
    tu_set(&S, 2);
    boot(&S);
    idle(200); /* encoders healthy */
    app_ack_t a = cmd(APP_CMD_ARM);
    assert_int_equal(a.detail, SAFETY_REFUSE_AIRSPEED_UNCOVERED);
    assert_true(airspeed(12.0f).ok);
    a = cmd(APP_CMD_ARM);
    assert_true(a.ok);
    assert_int_equal(a.mode, SAFETY_ARMED);
    assert_memory_equal(a.gains_hash, S.hash, GAINS_HASH_LEN);
    assert_int_equal(O.tlm.entry, 0);
}

static void test_link_timeout_from_armed_trips_to_fault_and_servo_returns_to_neutral(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    airspeed(12.0f);
    assert_true(cmd(APP_CMD_ARM).ok);
    /* push the wing slowly (a one-tick jump would be a glitch): feedback moves the flap */
    for (int k = 1; k <= 50; k++) {
        app_cmd_t hb = {.kind = APP_CMD_HEARTBEAT};
        step_cmds(&hb, 1, (uint16_t)(10 * k), (uint16_t)(4 * k));
    }
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
    assert_true(fabsf(O.beta_rad) > 0.0f);
    /* the counts dither by one (encoder noise), like a live wing held still; one frozen count
     * against the model's motion would trip sensor_inconsistent first (see the next test) */
    for (uint32_t k = 0; k <= P.safety.heartbeat_timeout_ticks; k++)
        step_cmds(NULL, 0, (uint16_t)(500 + (k & 1)), (uint16_t)(200 + (k & 1)));
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_HEARTBEAT);
    for (int k = 0; k < 2000 && fabsf(O.beta_rad) > 0.0f; k++) step_cmds(NULL, 0, 500, 200);
    assert_float_equal(O.pulse_us, 1500.0f, 1e-4f);
    app_ack_t a = cmd(APP_CMD_DISARM); /* clears: the condition (silence) is gone */
    assert_true(a.ok);
    assert_int_equal(a.mode, SAFETY_DISARMED);
}

static void test_counts_frozen_against_the_model_trip_sensor_inconsistent_only_when_armed(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    airspeed(12.0f);
    app_cmd_t hb = {.kind = APP_CMD_HEARTBEAT};
    /* disarmed: the same held, frozen wing never trips (the monitor only runs armed) */
    for (int k = 1; k <= 50; k++) step_cmds(&hb, 1, (uint16_t)(10 * k), (uint16_t)(4 * k));
    for (int k = 0; k < 1000; k++) step_cmds(&hb, 1, 500, 200);
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    for (int k = 49; k >= 0; k--) step_cmds(&hb, 1, (uint16_t)(10 * k), (uint16_t)(4 * k));
    idle(200);
    assert_true(cmd(APP_CMD_ARM).ok);
    for (int k = 1; k <= 50; k++) step_cmds(&hb, 1, (uint16_t)(10 * k), (uint16_t)(4 * k));
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
    /* held there by hand, both counts frozen: armed, but not a sensor fault */
    for (int j = 0; j < 400; j++) step_cmds(&hb, 1, 500, 200);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
    /* the pitch counter stays frozen (a dead cable keeps the last value) while the plunge
     * moves: after P.innov.persist_ticks ticks the monitor trips */
    uint32_t k = 0;
    while (O.tlm.mode == SAFETY_ARMED && k < 2000) {
        /* plunge moving (a triangle of +-20 counts), beyond the hold band */
        int32_t tri = (int32_t)(k % 80);
        step_cmds(&hb, 1, (uint16_t)(500 + (tri < 40 ? tri : 80 - tri)), 200);
        k++;
    }
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_SENSOR_INCONSISTENT);
    assert_true(k >= P.innov.persist_ticks); /* the hold restarted the persistence */
    assert_true(k < 2 * P.innov.persist_ticks);
    assert_true(O.tlm.cond_mask & (1u << SAFETY_TRIP_SENSOR_INCONSISTENT));
}

/* The tick runs the innovation monitor without checking its params (innov_update): they are
 * checked where they are made. A rig whose filter time overflows the filter gain to 0 (every
 * value finite and positive) is refused there; before, the monitor refused every tick and
 * never ran. */
static void test_params_from_a_rig_whose_innovation_filter_gain_is_unusable_are_refused(void **st)
{
    (void)st;
    app_params_t p;
    app_rig_t r = app_rig_config;
    assert_int_equal(app_params_from_rig(&p, &r, 1000.0f, NULL), 0);
    assert_true(innov_params_valid(&p.innov));
    r.innov_filter_s = 1e36f; /* x 1000 ticks/s: +inf, gain 1 / inf = 0 */
    assert_int_equal(app_params_from_rig(&p, &r, 1000.0f, NULL), -1);
    assert_false(innov_params_valid(&p.innov));
}

/* A rig value that would become an integer out of its type's range (a float converts to it
 * undefined) is refused where the params are made; values just inside are taken. */
static void test_params_whose_integer_conversions_would_overflow_are_refused(void **st)
{
    (void)st;
    app_params_t p;
    struct {
        size_t off;
        float bad, good;
    } c[] = {
        {offsetof(app_rig_t, innov_persist_s), 1e30f, 1e5f},
        {offsetof(app_rig_t, heartbeat_timeout_s), 5e6f, 9e5f},
        {offsetof(app_rig_t, enc_healthy_after_s), 1e30f, 1e5f},
        {offsetof(app_rig_t, overrun_limit_periods), 3e9f, 1e8f},
        {offsetof(app_rig_t, gain_blend_s), 70.0f, 65.0f},
        {offsetof(app_rig_t, telemetry_decimation_ticks), 65536.0f, 65535.0f},
        {offsetof(app_rig_t, glitch_plunge_speed_m_s), 1e30f, 1e3f},
        {offsetof(app_rig_t, glitch_pitch_rate_rad_s), 1e30f, 1e3f},
    };
    for (size_t i = 0; i < sizeof c / sizeof c[0]; i++) {
        app_rig_t r = app_rig_config;
        memcpy((char *)&r + c[i].off, &c[i].bad, sizeof(float));
        assert_int_equal(app_params_from_rig(&p, &r, 1000.0f, NULL), -1);
        memcpy((char *)&r + c[i].off, &c[i].good, sizeof(float));
        assert_int_equal(app_params_from_rig(&p, &r, 1000.0f, NULL), 0);
    }
    app_rig_t r = app_rig_config;
    assert_int_equal(app_params_from_rig(&p, &r, 0.5f, NULL), -1);
    assert_int_equal(app_params_from_rig(&p, &r, 2e6f, NULL), -1);
    assert_int_equal(app_params_from_rig(&p, &r, 20000.0f, NULL), 0);
}

static void test_invalid_command_while_armed_trips_but_only_nacks_when_disarmed(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    app_ack_t a = airspeed(-3.0f);
    assert_false(a.ok);
    assert_int_equal(a.reason, APP_NACK_BAD_ARG);
    assert_int_equal(a.mode, SAFETY_DISARMED);
    airspeed(12.0f);
    cmd(APP_CMD_ARM);
    a = airspeed(30.0f); /* not covered while armed */
    assert_int_equal(a.mode, SAFETY_FAULT);
    assert_int_equal(a.trip, SAFETY_TRIP_INVALID_CMD);
}

static void test_upload_commit_swaps_only_while_disarmed(void **st)
{
    (void)st;
    boot(NULL);
    idle(200);
    tu_set(&S, 2);
    for (uint16_t i = 0; i < 2; i++) {
        app_cmd_t c = {.kind = APP_CMD_UPLOAD_ENTRY, .seq = i};
        c.arg.upload = (app_upload_t){i, 2, {0}, {0}, &S.entry[i]};
        memcpy(c.arg.upload.set_name, S.name, GAINS_NAME_LEN);
        memcpy(c.arg.upload.set_hash, S.hash, GAINS_HASH_LEN);
        step_cmds(&c, 1, 0, 0);
        assert_true(O.acks[0].ok);
        assert_int_equal(O.acks[0].staged_count, i + 1);
    }
    app_ack_t a = cmd(APP_CMD_COMMIT_GAINS);
    assert_true(a.ok);
    assert_memory_equal(a.gains_hash, S.hash, GAINS_HASH_LEN);
    airspeed(17.0f);
    assert_true(cmd(APP_CMD_ARM).ok);
    app_cmd_t up = {.kind = APP_CMD_UPLOAD_ENTRY, .seq = 9};
    up.arg.upload = (app_upload_t){0, 2, {0}, {0}, &S.entry[0]};
    step_cmds(&up, 1, 0, 0);
    assert_false(O.acks[0].ok); /* an entry is never validated in an armed tick */
    assert_int_equal(O.acks[0].reason, APP_NACK_NOT_DISARMED);
    a = cmd(APP_CMD_COMMIT_GAINS);
    assert_false(a.ok);
    assert_int_equal(a.reason, APP_NACK_NOT_DISARMED);
    a = cmd(APP_CMD_SAVE_GAINS);
    assert_int_equal(a.reason, APP_NACK_NOT_DISARMED);
    cmd(APP_CMD_DISARM);
    assert_true(cmd(APP_CMD_SAVE_GAINS).ok);
    /* reboot without builtin: the saved set comes back */
    app_init(&A, &P, NULL);
    idle(1);
    assert_memory_equal(O.tlm.gains_hash, S.hash, GAINS_HASH_LEN);
}

static void test_telemetry_decimation_and_content(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    app_cmd_t c = {.kind = APP_CMD_SET_DECIMATION, .arg.decimation = 5};
    step_cmds(&c, 1, 0, 0);
    int frames = 0;
    for (int k = 0; k < 50; k++) {
        step_cmds(NULL, 0, (uint16_t)(3 * k), 0);
        if (O.telemetry_ready) {
            frames++;
            assert_int_equal(O.tlm.tick, tick - 1);
            assert_int_equal(O.tlm.counts[ENC_PLUNGE], 3 * k);
            assert_float_equal(O.tlm.y[0], 3e-5f * (float)k, 1e-8f);
        }
    }
    assert_int_equal(frames, 10);
    c.arg.decimation = 0;
    step_cmds(&c, 1, 0, 0);
    assert_int_equal(O.acks[0].reason, APP_NACK_BAD_ARG);
}

static void test_excitation_needs_armed_and_is_added_to_the_command(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    app_cmd_t c = {.kind = APP_CMD_EXC_START};
    c.arg.exc = (exc_config_t){.kind = EXC_STEP, .amplitude_rad = 0.01f, .duration_ticks = 100};
    step_cmds(&c, 1, 0, 0);
    assert_int_equal(O.acks[0].reason, APP_NACK_NOT_ARMED);
    airspeed(12.0f);
    cmd(APP_CMD_ARM);
    step_cmds(&c, 1, 0, 0);
    assert_true(O.acks[0].ok);
    assert_float_equal(O.tlm.exc_rad, 0.01f, 0.0f);
    assert_float_equal(O.tlm.beta_cmd_rad, O.tlm.u_fb_rad + 0.01f, 1e-7f);
    cmd(APP_CMD_DISARM);
    assert_false(A.exc.active);
}

static void test_glitch_while_disarmed_latches_fault_and_blocks_arming(void **st)
{
    (void)st;
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    airspeed(12.0f);
    step_cmds(NULL, 0, 30000, 0); /* one bad read, then the counter reads right again */
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    step_cmds(NULL, 0, 0, 0);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_ENC_GLITCH);
    app_ack_t a = cmd(APP_CMD_ARM);
    assert_int_equal(a.detail, SAFETY_REFUSE_IN_FAULT);
    a = cmd(APP_CMD_DISARM); /* encoders not yet healthy again */
    assert_false(a.ok);
    idle(200);
    assert_true(cmd(APP_CMD_DISARM).ok);
}


static app_cmd_t hb_cmd(void)
{
    app_cmd_t c = {.kind = APP_CMD_HEARTBEAT};
    return c;
}

/* Ticks with a heartbeat at counts (h, a). */
static void hold_at(int n, uint16_t h, uint16_t a)
{
    app_cmd_t hb = hb_cmd();
    for (int k = 0; k < n; k++) step_cmds(&hb, 1, h, a);
}

/* Moves the wing slowly (by hand) from the last counts to (h, a) along a straight line, at
 * most 1 count per tick on either axis, so both counters change throughout the move. */
static void move_to(uint16_t h, uint16_t a)
{
    app_cmd_t hb = hb_cmd();
    const int h0 = last_h, a0 = last_a;
    const int dh = (int)h - h0, da = (int)a - a0;
    const int n = abs(dh) > abs(da) ? abs(dh) : abs(da);
    for (int k = 1; k <= n; k++) step_cmds(&hb, 1, (uint16_t)(h0 + dh * k / n), (uint16_t)(a0 + da * k / n));
}

static void ready_to_fly(void)
{
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    assert_true(airspeed(12.0f).ok);
}

/* Armed on a 1-entry set at 12 m/s with heartbeats: the state for the estimate tests. */
static void arm_fixture(void)
{
    tu_set(&S, 1);
    boot(&S);
    idle(200);
    airspeed(12.0f);
    assert_true(cmd(APP_CMD_ARM).ok);
    app_cmd_t hb = {.kind = APP_CMD_HEARTBEAT};
    for (int k = 0; k < 20; k++) step_cmds(&hb, 1, (uint16_t)(k & 1), 0);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
}

/* A NaN estimate became a neutral flap while the rig stayed armed. In the
 * fixed build the same test saturates the Q-format estimate (the +32 deg case). */
static void test_nan_or_saturated_estimate_trips_estimate_invalid(void **st)
{
    (void)st;
    arm_fixture();
    A.obs.xhat[0] = NAN;
    A.obs.xhat_q[0] = INT32_MAX;
    app_cmd_t hb = {.kind = APP_CMD_HEARTBEAT};
    step_cmds(&hb, 1, 0, 0);
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_ESTIMATE_INVALID);
    assert_string_equal(safety_trip_names[O.tlm.trip], "estimate_invalid");
    for (int k = 0; k < 2000 && O.beta_rad != 0.0f; k++) step_cmds(&hb, 1, 0, 0);
    assert_float_equal(O.pulse_us, 1500.0f, 1e-4f);
    /* disarmed, a broken estimate is restarted, so the rig can be armed again */
    assert_true(cmd(APP_CMD_DISARM).ok);
    idle(5);
    assert_true(obs_estimate_valid(&A.obs, &gains_active(&A.gains)->entry[0]));
}

/* An observer whose innovation grows without bound flew open loop (float) or
 * drove the flap to the stop (fixed); an innovation of twice the travel trips it. */
static void test_innovation_beyond_twice_the_travel_trips_observer_diverged(void **st)
{
    (void)st;
    arm_fixture();
    app_cmd_t hb = {.kind = APP_CMD_HEARTBEAT};
    /* an estimate 0.1 m above a wing at 0 (plunge travel 0.04 m): the innovation is -0.1 m */
    gains_entry_t *e = &A.gains.set[A.gains.active].entry[0];
    A.obs.xhat[0] = 0.1f;
    A.obs.xhat_q[0] = (int32_t)ldexpf(0.1f, e->q.x);
    A.obs.innov[0] = -0.1f;
    step_cmds(&hb, 1, 0, 0);
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_OBSERVER_DIVERGED);
    assert_string_equal(safety_trip_names[O.tlm.trip], "observer_diverged");
    /* within the bound: no trip (a release from 10 mm has a 10 mm innovation) */
    arm_fixture();
    A.obs.innov[0] = 0.05f;
    step_cmds(&hb, 1, 0, 0);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
}

static void test_arm_on_release_arms_on_the_first_tick_the_wing_moves_after_a_hold(void **st)
{
    (void)st;
    ready_to_fly();
    move_to(300, 0); /* the hand moves the wing: not a hold */
    app_ack_t a = cmd(APP_CMD_ARM_ON_RELEASE);
    assert_true(a.ok);
    assert_int_equal(a.mode, SAFETY_DISARMED);
    move_to(600, 20);
    assert_int_equal(O.tlm.release, APP_RELEASE_WAITING);
    assert_true(O.tlm.status_bits & (1u << APP_STATUS_ARM_ON_RELEASE));
    hold_at((int)P.hold_ticks + 500, 600, 20); /* held: ready, still disarmed */
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    assert_true(O.tlm.status_bits & (1u << APP_STATUS_WING_HELD));
    /* counts inside the band (noise) are still the hold */
    for (int k = 0; k < 400; k++)
        hold_at(1, (uint16_t)(600 + (k % 3 == 0 ? P.hold_band_counts - 1 : -1)), (uint16_t)(20 + (k & 1)));
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    /* released: the first tick a count leaves the band is the tick it arms */
    app_cmd_t hb = hb_cmd();
    step_cmds(&hb, 1, (uint16_t)(600 + P.hold_band_counts + 2), 20);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
    assert_int_equal(O.tlm.release, APP_RELEASE_ARMED);
    assert_false(O.tlm.status_bits & (1u << APP_STATUS_ARM_ON_RELEASE));
    /* the observer started from the held wing: measured positions, zero rates */
    assert_float_equal(O.tlm.xhat[0], 600.0f * P.enc.m_per_count, 2e-4f);
}

static void test_arm_on_release_a_hand_easing_the_wing_slowly_only_restarts_the_hold(void **st)
{
    (void)st;
    ready_to_fly();
    assert_true(cmd(APP_CMD_ARM_ON_RELEASE).ok);
    hold_at((int)P.hold_ticks + 10, 0, 0);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    /* 1 count every 10 ticks (0.1 counts/ms): out of the band after a while, never fast */
    app_cmd_t hb = hb_cmd();
    for (int k = 1; k <= 3000; k++) step_cmds(&hb, 1, (uint16_t)(k / 10), 0);
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    /* the wing comes to rest there, held again; then the real release */
    hold_at((int)P.hold_ticks + 10, 300, 0);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    step_cmds(&hb, 1, 303, 0);
    step_cmds(&hb, 1, 308, 0);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
}

static void test_arm_on_release_a_hold_past_the_timeout_cancels_it(void **st)
{
    (void)st;
    ready_to_fly();
    P.release_timeout_ticks = 1000;
    move_to(200, 0);
    assert_true(cmd(APP_CMD_ARM_ON_RELEASE).ok);
    hold_at((int)(P.hold_ticks + P.release_timeout_ticks) + 2, 200, 0);
    assert_int_equal(O.tlm.release, APP_RELEASE_CANCEL_TIMEOUT);
    move_to(400, 0);
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
}

static void test_arm_on_release_is_cancelled_by_silence_disarm_and_refused_guards(void **st)
{
    (void)st;
    ready_to_fly();
    assert_true(cmd(APP_CMD_ARM_ON_RELEASE).ok);
    idle((int)P.safety.heartbeat_timeout_ticks + 2); /* no heartbeat */
    assert_int_equal(O.tlm.release, APP_RELEASE_CANCEL_HEARTBEAT);
    hold_at(10, 0, 0);
    assert_true(cmd(APP_CMD_ARM_ON_RELEASE).ok);
    assert_true(cmd(APP_CMD_DISARM).ok);
    assert_int_equal(O.tlm.release, APP_RELEASE_CANCEL_DISARM);
    /* an airspeed the set does not cover: refused at once, with the reason */
    assert_true(airspeed(30.0f).ok);
    app_ack_t a = cmd(APP_CMD_ARM_ON_RELEASE);
    assert_false(a.ok);
    assert_int_equal(a.reason, APP_NACK_ARM_REFUSED);
    assert_int_equal(a.detail, SAFETY_REFUSE_AIRSPEED_UNCOVERED);
}

static void test_reset_clears_a_fault_only_once_its_condition_is_gone_and_names_it(void **st)
{
    (void)st;
    ready_to_fly();
    assert_true(cmd(APP_CMD_ARM).ok);
    /* pitch past the +13 deg stall: 10000 counts/rev, 13 deg = 361 counts */
    move_to(30, 400);
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_STALL);
    app_ack_t a = cmd(APP_CMD_RESET);
    assert_false(a.ok);
    assert_int_equal(a.detail, SAFETY_REFUSE_LIMIT_EXCEEDED);
    assert_true(a.cond_mask & (1u << SAFETY_TRIP_STALL));
    assert_float_equal(a.alpha_rad, 400.0f * P.enc.rad_per_count, 1e-5f);
    assert_float_equal(a.limit, P.safety.stall_pos_rad, 1e-6f);
    assert_int_equal(a.mode, SAFETY_FAULT);
    /* the arm verb on a fault is refused as such, and so is an arm on release */
    assert_int_equal(cmd(APP_CMD_ARM).detail, SAFETY_REFUSE_IN_FAULT);
    assert_int_equal(cmd(APP_CMD_ARM_ON_RELEASE).reason, APP_NACK_NOT_DISARMED);
    move_to(0, 0);
    a = cmd(APP_CMD_RESET);
    assert_true(a.ok);
    assert_int_equal(a.mode, SAFETY_DISARMED);
    assert_int_equal(a.trip, SAFETY_TRIP_NONE);
    /* reset while disarmed or armed changes nothing */
    assert_true(cmd(APP_CMD_RESET).ok);
    assert_true(cmd(APP_CMD_ARM).ok);
    a = cmd(APP_CMD_RESET);
    assert_true(a.ok);
    assert_int_equal(a.mode, SAFETY_ARMED);
}

static void test_a_hand_pushing_and_holding_an_armed_wing_never_trips_a_dead_encoder_does(void **st)
{
    (void)st;
    ready_to_fly();
    assert_true(cmd(APP_CMD_ARM).ok);
    /* a hand pushes the armed wing (both counters move), holds it, lets it go back */
    move_to(800, 60);
    hold_at(3000, 800, 60);
    move_to(0, 0);
    hold_at(500, 0, 0);
    assert_int_equal(O.tlm.mode, SAFETY_ARMED);
    /* the pitch encoder dies (frozen at 100 counts) while the plunge moves */
    move_to(40, 100);
    uint32_t k = 0;
    app_cmd_t hb = hb_cmd();
    while (O.tlm.mode == SAFETY_ARMED && k < 4000) {
        int32_t tri = (int32_t)(k % 80);
        step_cmds(&hb, 1, (uint16_t)(40 + (tri < 40 ? tri : 80 - tri)), 100);
        k++;
    }
    assert_int_equal(O.tlm.mode, SAFETY_FAULT);
    assert_int_equal(O.tlm.trip, SAFETY_TRIP_SENSOR_INCONSISTENT);
}

/* The arm at a release: it flies only the set the ARM_ON_RELEASE named. A
 * request naming another set is refused with hash_mismatch; a COMMIT while waiting swaps the set,
 * and the release then does not arm (cancelled_gains_changed). */
static void test_arm_on_release_flies_only_the_set_it_named(void **st)
{
    (void)st;
    ready_to_fly();
    app_cmd_t c = {.kind = APP_CMD_ARM_ON_RELEASE, .seq = 5};
    memset(c.arg.arm_hash, 0x5A, GAINS_HASH_LEN);
    step_cmds(&c, 1, 0, 0);
    assert_false(O.acks[0].ok);
    assert_int_equal(O.acks[0].reason, APP_NACK_HASH_MISMATCH);
    assert_int_equal(O.tlm.release, APP_RELEASE_NONE);
    assert_true(cmd(APP_CMD_ARM_ON_RELEASE).ok);
    hold_at((int)P.hold_ticks + 10, 0, 0);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    /* while held (disarmed), another set B is uploaded and committed */
    gains_set_t B = S;
    B.hash[0] ^= 0xFFu;
    app_cmd_t up = {.kind = APP_CMD_UPLOAD_ENTRY, .seq = 6};
    up.arg.upload = (app_upload_t){0, 1, {0}, {0}, &B.entry[0]};
    memcpy(up.arg.upload.set_name, B.name, GAINS_NAME_LEN);
    memcpy(up.arg.upload.set_hash, B.hash, GAINS_HASH_LEN);
    step_cmds(&up, 1, 0, 0);
    assert_true(O.acks[0].ok);
    assert_true(cmd(APP_CMD_COMMIT_GAINS).ok);
    assert_memory_equal(gains_active(&A.gains)->hash, B.hash, GAINS_HASH_LEN);
    hold_at(10, 0, 0);
    assert_int_equal(O.tlm.release, APP_RELEASE_HELD);
    app_cmd_t hb = hb_cmd();
    step_cmds(&hb, 1, (uint16_t)(P.hold_band_counts + 2), 0); /* the release */
    assert_int_equal(O.tlm.mode, SAFETY_DISARMED);
    assert_int_equal(O.tlm.release, APP_RELEASE_CANCEL_GAINS);
    assert_string_equal(app_release_names[O.tlm.release], "cancelled_gains_changed");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_boots_disarmed_at_neutral_pulse_without_gains),
        cmocka_unit_test(test_arm_with_builtin_gains_and_covered_airspeed),
        cmocka_unit_test(test_link_timeout_from_armed_trips_to_fault_and_servo_returns_to_neutral),
        cmocka_unit_test(test_counts_frozen_against_the_model_trip_sensor_inconsistent_only_when_armed),
        cmocka_unit_test(test_params_from_a_rig_whose_innovation_filter_gain_is_unusable_are_refused),
        cmocka_unit_test(test_params_whose_integer_conversions_would_overflow_are_refused),
        cmocka_unit_test(test_invalid_command_while_armed_trips_but_only_nacks_when_disarmed),
        cmocka_unit_test(test_upload_commit_swaps_only_while_disarmed),
        cmocka_unit_test(test_telemetry_decimation_and_content),
        cmocka_unit_test(test_excitation_needs_armed_and_is_added_to_the_command),
        cmocka_unit_test(test_glitch_while_disarmed_latches_fault_and_blocks_arming),
        cmocka_unit_test(test_nan_or_saturated_estimate_trips_estimate_invalid),
        cmocka_unit_test(test_innovation_beyond_twice_the_travel_trips_observer_diverged),
        cmocka_unit_test(test_arm_on_release_arms_on_the_first_tick_the_wing_moves_after_a_hold),
        cmocka_unit_test(test_arm_on_release_a_hand_easing_the_wing_slowly_only_restarts_the_hold),
        cmocka_unit_test(test_arm_on_release_a_hold_past_the_timeout_cancels_it),
        cmocka_unit_test(test_arm_on_release_is_cancelled_by_silence_disarm_and_refused_guards),
        cmocka_unit_test(test_reset_clears_a_fault_only_once_its_condition_is_gone_and_names_it),
        cmocka_unit_test(test_a_hand_pushing_and_holding_an_armed_wing_never_trips_a_dead_encoder_does),
        cmocka_unit_test(test_arm_on_release_flies_only_the_set_it_named),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
