/* main.c: the STM32F4 firmware: init the board, then one app_step() per tick; board glue only, no control decisions here. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board_stm32f4.h"

static_assert((int)ENC_PLUNGE == (int)BOARD_ENC_PLUNGE && (int)ENC_PITCH == (int)BOARD_ENC_PITCH &&
                  (int)ENC_COUNT == (int)BOARD_ENC_COUNT,
              "core and board encoder orders agree");

/* gains_storage_t callbacks onto the board's raw A/B slots (the core owns the record format). */
static int storage_read(void *ctx, unsigned slot, uint32_t offset, void *buf, uint32_t len)
{
    (void)ctx;
    return board_read_gain_slot((board_gain_slot_t)slot, offset, buf, len);
}

static int storage_erase(void *ctx, unsigned slot)
{
    (void)ctx;
    return board_erase_gain_slot((board_gain_slot_t)slot);
}

static int storage_write(void *ctx, unsigned slot, uint32_t offset, const void *buf, uint32_t len)
{
    (void)ctx;
    return board_write_gain_slot((board_gain_slot_t)slot, offset, buf, len);
}

/* The core's float pulse width to the board's integer ns, rounded; anything not a plausible
 * pulse (NaN included: every comparison fails) becomes 0, which the board clamps to its
 * minimum. The core's safety machine, not this glue, decides when the servo goes neutral. */
static uint32_t pulse_us_to_ns(float pulse_us)
{
    if (!(pulse_us > 0.0f && pulse_us < 4.0e6f)) {
        return 0u;
    }
    return (uint32_t)(pulse_us * 1000.0f + 0.5f);
}

int main(void)
{
    const board_config_t cfg = BOARD_CONFIG_DEFAULT;
    int rc = board_init(&cfg);
    if (rc != 0) {
        board_fatal(board_err_name((board_err_t)-rc));
    }
    /* Static storage: the app state holds matrices and scratch space too large for the stack. */
    static app_params_t params;
    static app_state_t state;
    static app_out_t out;
    static const gains_storage_t storage = {
        .ctx = NULL,
        .slot_size = 16384u,
        .read = storage_read,
        .erase = storage_erase,
        .write = storage_write,
    };
    static_assert(sizeof(app_state_t) > 0, "app state");
    if (board_get_gain_slot_bytes() != storage.slot_size) {
        board_fatal("gain slot size");
    }
    app_params_default(&params, (float)cfg.tick_hz, &storage);
    /* No built-in gain set yet (build/gen/gains_default.h): arming is refused until a set is
     * uploaded or found in storage. */
    (void)app_init(&state, &params, NULL);

    app_in_t in;
    memset(&in, 0, sizeof in);
    for (;;) {
        uint32_t missed = board_wait_tick();
        in.tick = board_get_tick_count();
        in.overrun = missed != 0u;
        board_read_encoder_counts(in.enc_raw_counts);
        /* Link layer pending: bytes -> app_cmd_t and app_out -> frames belong to the core's
         * link layer (proto_rx_step + command/telemetry mapping), which has not landed. */
        in.cmds = NULL;
        in.n_cmds = 0u;
        (void)app_step(&state, &params, &in, &out);
        (void)board_write_servo_pulse_ns(pulse_us_to_ns(out.pulse_us));
    }
}
