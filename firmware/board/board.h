/* board.h: the one hardware boundary between the portable control core and a board (STM32F4, host). */
#ifndef AEROCTL_BOARD_H
#define AEROCTL_BOARD_H

/*
 * Contract
 * --------
 * - No vendor types, no floats: the same header serves the float and the fixed-point builds
 *   and the host board (firmware/board/host, against hostsim).
 * - The board converts units only (ns to timer compare, hardware counter to uint16_t). Encoder
 *   unwrapping, scaling, servo shaping and every control decision live in firmware/core.
 * - Functions that can fail return 0 or a negative board_err_t. None of them blocks except
 *   board_wait_tick(), board_erase_gain_slot() and board_erase_replay_region() (flash sector
 *   erases, only while disarmed).
 * - Call order: board_init() once, then the tick loop:
 *       board_wait_tick(); board_read_encoder_counts(); board_read_link_bytes();
 *       <app_step>; board_write_servo_pulse_ns(); board_write_link_bytes();
 */

#include <assert.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Negative error codes (returned as -BOARD_ERR_x). */
typedef enum {
    BOARD_OK = 0,
    BOARD_ERR_ARG,         /* argument out of range (slot, offset, length, rate) */
    BOARD_ERR_NOT_ERASED,  /* flash write (gain slot, replay region) over bytes not erased (0xFF) */
    BOARD_ERR_FLASH,       /* flash controller reported an error, or verify failed */
    BOARD_ERR_UNSUPPORTED, /* feature not available on this board or in this mode */
    BOARD_ERR_COUNT
} board_err_t;

/* Where the encoder counts come from and what paces the tick. */
typedef enum {
    BOARD_INPUT_ENCODER = 0, /* quadrature timers; tick from the board's timer */
    BOARD_INPUT_HIL,         /* counts arrive as HIL sensor frames; each frame is one tick */
    BOARD_INPUT_COUNT
} board_input_mode_t;

/* Encoder channels, the order of board_read_encoder_counts()'s array. */
typedef enum { BOARD_ENC_PLUNGE = 0, BOARD_ENC_PITCH, BOARD_ENC_COUNT } board_enc_t;

/* Gain storage: two raw slots; the core owns the record format and the A/B policy. */
typedef enum { BOARD_GAIN_SLOT_A = 0, BOARD_GAIN_SLOT_B, BOARD_GAIN_SLOT_COUNT } board_gain_slot_t;

/* Codes passed to board_exit(); in emulation they become the emulator's exit status. */
typedef enum {
    BOARD_EXIT_OK = 0,        /* orderly end (test-end command) */
    BOARD_EXIT_FAIL = 1,      /* a self-test or a test command failed */
    BOARD_EXIT_FATAL = 2,     /* software called board_fatal() */
    BOARD_EXIT_HARDFAULT = 3, /* CPU fault handler */
    BOARD_EXIT_COUNT
} board_exit_t;

/* Const board configuration (pulse calibration comes from the rig model file's [servo]). */
typedef struct {
    board_input_mode_t input_mode;
    uint32_t tick_hz;          /* control tick, default 1000 */
    uint32_t pwm_frame_hz;     /* servo PWM frame rate, 50 (analog) .. 333 (digital) */
    uint32_t pulse_neutral_ns; /* flap neutral; held at init, on fault and on exit */
    uint32_t pulse_min_ns;     /* hard output limits: every pulse is clamped to them */
    uint32_t pulse_max_ns;
    uint32_t link_baud; /* USART baud rate of the link (ignored by emulators) */
} board_config_t;

#define BOARD_PWM_FRAME_MIN_HZ 50u
#define BOARD_PWM_FRAME_MAX_HZ 333u

/* Defaults: 1 kHz tick, 50 Hz analog servo, 1500 us neutral, 1180..1820 us (+-32 deg at
 * 10 us/deg), 2 000 000 Bd. Link budget (8N1, 10 bits a byte): the 146 B
 * telemetry frame at the full 1 kHz tick is 1.46 Mbit/s, 73 % of 2 Mbaud (921600 Bd carried
 * 631 frames/s at most); at the default 100 Hz it is 7 %. USART1 on the 84 MHz APB2 divides
 * to 2 Mbaud exactly (BRR 42); 115200 Bd overflowed the outbox even at 100 Hz
 * (tests/firmware/board/test_link_budget.py). USART2/3 on the 42 MHz APB1 divide to it exactly
 * too (BRR 21). The crystal, pins and flash layout of the STM32F4 are its board profile's
 * (firmware/board/stm32f4/boards). */
#define BOARD_CONFIG_DEFAULT                                                                                           \
    {                                                                                                                  \
        .input_mode = BOARD_INPUT_ENCODER, .tick_hz = 1000u, .pwm_frame_hz = 50u, .pulse_neutral_ns = 1500000u,        \
        .pulse_min_ns = 1180000u, .pulse_max_ns = 1820000u, .link_baud = 2000000u                                      \
    }

/* What board_init() found out; also readable later through board_get_info(). */
typedef struct {
    bool emulated;            /* running in an emulator (no clock tree, no flash controller) */
    bool gain_flash;          /* gain slots are real flash (false: RAM-backed fallback) */
    uint32_t core_clock_hz;   /* CPU / SysTick clock */
    uint32_t gain_slot_bytes; /* size of each gain slot */
    uint32_t reset_flags;     /* STM32F4: RCC_CSR reset flags at boot (bit 29 watchdog, 25 brown-out,
                                 26 pin, 27 power-on, 28 software); 0 elsewhere */
    bool clock_from_crystal;  /* STM32F4: the PLL runs from the crystal (false: HSI fallback) */
    bool bor_level3;          /* STM32F4: brown-out reset at level 3 (~2.8 V) in the option bytes */
} board_info_t;

/* Bring up clocks, encoders, PWM (at neutral), link, gain storage and the tick.
 * Returns 0 or -BOARD_ERR_ARG (bad config) / -BOARD_ERR_UNSUPPORTED (mode not available). */
int board_init(const board_config_t *cfg);
void board_get_info(board_info_t *info);

/* Raw 16-bit wrapping counters, indexed by board_enc_t (in HIL mode: the latest frame's). */
void board_read_encoder_counts(uint16_t counts[BOARD_ENC_COUNT]);

/* Newest servo command; clamped to [pulse_min_ns, pulse_max_ns]; the hardware latches it at
 * the next PWM frame. Returns 0, or 1 when the value was clamped. ns because one 0.016 deg
 * servo step is 0.16 us at 10 us/deg. */
int board_write_servo_pulse_ns(uint32_t pulse_ns);
/* 50..333 Hz; -BOARD_ERR_ARG outside, or when the current pulse would not fit the frame. */
int board_set_pwm_frame_hz(uint32_t frame_hz);

/* Link byte I/O through ring buffers, never blocking: read returns how many bytes were
 * copied (0 when none); write returns how many were queued (less than len when the ring is
 * full; the caller keeps the rest). */
size_t board_read_link_bytes(uint8_t *buf, size_t cap);
size_t board_write_link_bytes(const uint8_t *buf, size_t len);
/* Counters for telemetry: bytes dropped because the rx ring was full / hardware overruns. */
uint32_t board_get_link_rx_dropped(void);

/* Sleep until the next tick starts. Returns how many tick boundaries passed while the
 * previous step was still running: 0 on time, >0 = overrun (returns at once, no sleep). */
uint32_t board_wait_tick(void);
/* Ticks started since board_init (wraps after 49 days at 1 kHz). */
uint32_t board_get_tick_count(void);
/* Time since boot in microseconds, monotonic. */
uint64_t board_get_time_us(void);

/* Raw gain slots. Erased bytes read 0xFF; a write may only go to erased bytes. */
uint32_t board_get_gain_slot_bytes(void);
int board_read_gain_slot(board_gain_slot_t slot, uint32_t offset, uint8_t *buf, uint32_t len);
int board_erase_gain_slot(board_gain_slot_t slot);
int board_write_gain_slot(board_gain_slot_t slot, uint32_t offset, const uint8_t *buf, uint32_t len);

/* Raw replay-floor region: one region of board_get_replay_region_bytes() (firmware/core/
 * replay_store.h owns the record format and the policy). Erased bytes read 0xFF; a write may
 * only go to erased bytes. The erase blocks like a gain-slot erase: only while disarmed. On
 * hardware the region is real flash and survives a reboot; in emulation (or on the host
 * without a flash file) it is RAM, so the floor is lost with the power, as before. */
uint32_t board_get_replay_region_bytes(void);
int board_read_replay_region(uint32_t offset, uint8_t *buf, uint32_t len);
int board_erase_replay_region(void);
int board_write_replay_region(uint32_t offset, const uint8_t *buf, uint32_t len);

/* Servo to neutral, then end: in emulation the emulator exits with `code`; on hardware the
 * board stays parked with the servo at neutral. board_fatal() is board_exit(BOARD_EXIT_FATAL)
 * after reporting `reason` on the link. */
_Noreturn void board_exit(int code);
_Noreturn void board_fatal(const char *reason);

/* Name tables (for messages and tests), shared by every board. */
static inline const char *board_err_name(board_err_t err)
{
    static const char *const names[] = {"ok", "bad argument", "not erased", "flash error", "unsupported"};
    static_assert(sizeof names / sizeof names[0] == BOARD_ERR_COUNT, "board_err_t names");
    return ((unsigned)err < BOARD_ERR_COUNT) ? names[err] : "unknown";
}
static inline const char *board_input_mode_name(board_input_mode_t mode)
{
    static const char *const names[] = {"encoder", "hil"};
    static_assert(sizeof names / sizeof names[0] == BOARD_INPUT_COUNT, "input mode names");
    return ((unsigned)mode < BOARD_INPUT_COUNT) ? names[mode] : "unknown";
}

#endif /* AEROCTL_BOARD_H */
