/* main_tickcost.c: measurement image for `make tick-cost`: the real board and core with a synthetic 12-state gain set, armed through app_step commands, fed synthetic encoder counts. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board_stm32f4.h"
#include "rig_config.h" /* build/gen: the rig and policy values (aeroctl.rigcodegen) */

/*
 * What runs: board_init (default config: encoder mode, SysTick 1 kHz), app_init with a
 * synthetic 12-state set (six damped rotations with weak coupling; C picks states 0 and 1),
 * SET_AIRSPEED at tick 1, ARM at tick ARM_TICK, a heartbeat every 50 ticks, so from the arm
 * on every app_step runs encoder, observer, feedback, servo shaping, safety and telemetry
 * assembly (every `telemetry_decimation` ticks). The counts are a 5 Hz oscillation that
 * does not respond to the flap: this image measures cost, not control.
 * tools/qemu-plugin/tick_cost.py counts the instructions of every app_step call; the
 * window line printed on USART1 at the end tells it which calls were armed and settled.
 * Exit: BOARD_EXIT_OK when the loop stayed armed over the whole window, else BOARD_EXIT_FAIL.
 */

#define ARM_TICK 200u      /* encoders are healthy after 100 ticks */
#define WINDOW_BEGIN 300u  /* after the 50-tick gain blend */
#define WINDOW_END 800u    /* 500 ticks, a multiple of the telemetry decimation */
#define N_STATES 12u

static void synth_entry(gains_entry_t *e)
{
    memset(e, 0, sizeof *e);
    e->n_states = N_STATES;
    e->airspeed_lo_m_s = 10.0f;
    e->airspeed_hi_m_s = 30.0f;
    e->design_airspeed_m_s = 20.0f;
    e->tick_hz = 1000.0f;
    /* 2x2 blocks r*[c s; -s c], block b at angle 0.01*(b+1) rad per tick, r = 0.995. */
    static const float cs[6][2] = {{0.99995000f, 0.00999983f}, {0.99980001f, 0.01999867f},
                                   {0.99955003f, 0.02999550f}, {0.99920011f, 0.03998933f},
                                   {0.99875026f, 0.04997917f}, {0.99820054f, 0.05996401f}};
    for (unsigned b = 0; b < 6u; b++) {
        unsigned i = 2u * b;
        e->Phi[i * 16u + i] = 0.995f * cs[b][0];
        e->Phi[i * 16u + i + 1u] = 0.995f * cs[b][1];
        e->Phi[(i + 1u) * 16u + i] = -0.995f * cs[b][1];
        e->Phi[(i + 1u) * 16u + i + 1u] = 0.995f * cs[b][0];
        if (b > 0u) {
            e->Phi[i * 16u + i - 1u] = 0.002f; /* weak chain coupling: a full matrix product */
        }
    }
    for (unsigned i = 0; i < N_STATES; i++) {
        e->Gamma[i] = 0.001f * (float)(i + 1u);
        e->K[i] = 0.05f - 0.005f * (float)i;
        e->L[i * 2u + 0u] = (i == 0u) ? 0.2f : 0.01f;
        e->L[i * 2u + 1u] = (i == 1u) ? 0.2f : 0.01f;
    }
    e->C[0 * 16 + 0] = 1.0f;
    e->C[1 * 16 + 1] = 1.0f;
    e->q = (gains_qfmt_t){.phi = 30, .gamma = 30, .l = 30, .c = 30, .k = 28, .x = 24, .y = 26, .u = 26};
}

static void link_print(const char *s)
{
    size_t len = strlen(s);
    size_t done = 0;
    while (done < len) {
        done += board_write_link_bytes((const uint8_t *)s + done, len - done);
        (void)board_wait_tick();
    }
    for (int i = 0; i < 5; i++) {
        (void)board_wait_tick(); /* let the tx interrupt drain the ring */
    }
}

static char *put_u32(char *p, uint32_t v)
{
    char tmp[10];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    while (n > 0) {
        *p++ = tmp[--n];
    }
    return p;
}

int main(void)
{
    const board_config_t cfg = BOARD_CONFIG_DEFAULT;
    if (board_init(&cfg) != 0) {
        board_fatal("board_init");
    }
    static app_params_t params;
    static app_state_t state;
    static app_out_t out;
    static gains_set_t set;
    if (app_params_from_rig(&params, &app_rig_config, (float)cfg.tick_hz, NULL) != 0) {
        board_fatal("rig parameters");
    }
    memset(&set, 0, sizeof set);
    strcpy(set.name, "tickcost-synthetic-12");
    for (unsigned i = 0; i < GAINS_HASH_LEN; i++) {
        set.hash[i] = (uint8_t)(0x5A ^ i);
    }
    set.n_entries = 1;
    synth_entry(&set.entry[0]);
    if (gains_entry_finalize(&set.entry[0]) != 0 || app_init(&state, &params, &set) != 0) {
        link_print("tickcost gains refused\n");
        board_exit(BOARD_EXIT_FAIL);
    }

    app_in_t in;
    memset(&in, 0, sizeof in);
    app_cmd_t cmd;
    float osc_c = 1.0f, osc_s = 0.0f; /* 5 Hz rotation: cos/sin(2 pi 5 / 1000) */
    bool ok = true;
    for (uint32_t k = 0; k < WINDOW_END; k++) {
        uint32_t missed = board_wait_tick();
        in.tick = k;
        in.missed_ticks = missed;
        float c = osc_c * 0.99950656f - osc_s * 0.03141076f;
        osc_s = osc_s * 0.99950656f + osc_c * 0.03141076f;
        osc_c = c;
        in.enc_raw_counts[ENC_PLUNGE] = (uint16_t)(int16_t)(300.0f * osc_c);
        in.enc_raw_counts[ENC_PITCH] = (uint16_t)(int16_t)(150.0f * osc_s);
        memset(&cmd, 0, sizeof cmd);
        cmd.seq = k;
        if (k == 1u) {
            cmd.kind = APP_CMD_SET_AIRSPEED;
            cmd.arg.airspeed_m_s = 20.0f;
        } else if (k == ARM_TICK) {
            cmd.kind = APP_CMD_ARM;
        } else if (k % 50u == 0u) {
            cmd.kind = APP_CMD_HEARTBEAT;
        }
        in.cmds = &cmd;
        in.n_cmds = cmd.kind == APP_CMD_NONE ? 0u : 1u;
        (void)app_step(&state, &params, &in, &out);
        (void)board_write_servo_pulse_ns((uint32_t)(out.pulse_us * 1000.0f + 0.5f));
        if (k >= ARM_TICK + 1u && state.safety.mode != SAFETY_ARMED) {
            ok = false;
        }
    }
    char line[96];
    char *p = line;
    const char *head = ok ? "tickcost armed window=" : "tickcost NOT-ARMED window=";
    memcpy(p, head, strlen(head));
    p += strlen(head);
    p = put_u32(p, WINDOW_BEGIN);
    *p++ = '.';
    *p++ = '.';
    p = put_u32(p, WINDOW_END);
    *p++ = '\n';
    *p = '\0';
    link_print(line);
    board_exit(ok ? BOARD_EXIT_OK : BOARD_EXIT_FAIL);
}
