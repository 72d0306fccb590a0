/* board_stm32f4.c: board.h on an STM32F405/407 at register level: clocks, encoder timers, servo PWM, USART link, SysTick tick and TIM5 time base, watchdog, brown-out level, flash gain slots and replay region, fault exit. */
#include "board_stm32f4.h"

#include <string.h>

#include "board_profile.h" /* build/gen/board/<BOARD>: the board file's pins, clocks, flash layout */
#include "board_ring.h"
#include "pwm_ticks.h"
#include "semihost.h"
#include "stm32f405_regs.h"

/*
 * Resources (pins, crystal and flash sectors from the board profile, aeroctl.boardcodegen)
 *   plunge encoder  TIM3 CH1/CH2, encoder mode 3 (x4)
 *   pitch encoder   TIM4 CH1/CH2
 *   servo PWM       TIM2 CH1, 32-bit, no prescaler: 1 tick = 1/84 MHz = 11.9 ns
 *   link            USART1, 2 or 3, RXNE/TXE interrupts into ring buffers
 *   tick            SysTick from the core clock wakes the loop; on silicon TIM5 counts
 *                   microseconds (32 bits, extended to 64), and the tick count, the missed
 *                   ticks and board time come from it, so a flash stall is counted in full
 *   watchdog        IWDG, started by the first board_wait_tick(), fed only there when the
 *                   loop is on time (README "Watchdog and power")
 *   gain slots      two 16 KiB flash sectors; RAM in emulation
 *   replay region   one 16 KiB flash sector (1024 floor records); 512 B of RAM in emulation (the
 *                   RAM left beside the gain slots' copies; lost at reset like any RAM)
 * The board state is one file-scope struct: interrupt handlers have no other way to reach
 * it. It is private to this file; the portable core never sees it.
 */

/* The board file was checked by the generator; the limits are checked again here so that a
 * hand-edited board_profile.h cannot build a clock tree outside DS8626 / RM0090. */
static_assert(BOARD_HSE_BYPASS ? (BOARD_HSE_HZ >= 1000000u && BOARD_HSE_HZ <= 50000000u)
                               : (BOARD_HSE_HZ >= 4000000u && BOARD_HSE_HZ <= 26000000u),
              "HSE outside 4-26 MHz (crystal) / 1-50 MHz (bypass)");
static_assert(BOARD_PLL_M >= 2u && BOARD_PLL_M <= 63u, "PLLM outside 2-63");
static_assert(BOARD_HSE_HZ % BOARD_PLL_M == 0u && BOARD_HSE_HZ / BOARD_PLL_M >= 1000000u &&
                  BOARD_HSE_HZ / BOARD_PLL_M <= 2000000u,
              "VCO input outside 1-2 MHz");
static_assert(16000000u / BOARD_PLL_M_HSI == BOARD_HSE_HZ / BOARD_PLL_M, "HSI fallback VCO input");
static_assert(BOARD_PLL_N >= 50u && BOARD_PLL_N <= 432u, "PLLN outside 50-432");
#define BOARD_VCO_HZ ((BOARD_HSE_HZ / BOARD_PLL_M) * BOARD_PLL_N)
static_assert(BOARD_VCO_HZ >= 100000000u && BOARD_VCO_HZ <= 432000000u, "VCO outside 100-432 MHz");
static_assert(BOARD_PLL_P == 2u || BOARD_PLL_P == 4u || BOARD_PLL_P == 6u || BOARD_PLL_P == 8u, "PLLP");
static_assert(BOARD_VCO_HZ / BOARD_PLL_P == BOARD_SYSCLK_HZ && BOARD_SYSCLK_HZ <= 168000000u, "SYSCLK above 168 MHz");
static_assert(BOARD_PLL_Q >= 2u && BOARD_PLL_Q <= 15u && BOARD_VCO_HZ / BOARD_PLL_Q <= 48000000u,
              "48 MHz clock above 48 MHz");
static_assert(BOARD_SYSCLK_HZ / BOARD_AHB_DIV == BOARD_HCLK_HZ && BOARD_HCLK_HZ % 1000000u == 0u, "HCLK");
static_assert(BOARD_HCLK_HZ / BOARD_APB1_DIV == BOARD_APB1_HZ && BOARD_APB1_HZ <= 42000000u, "APB1 above 42 MHz");
static_assert(BOARD_HCLK_HZ / BOARD_APB2_DIV == BOARD_APB2_HZ && BOARD_APB2_HZ <= 84000000u, "APB2 above 84 MHz");
static_assert(BOARD_APB1_TIMER_HZ == (BOARD_APB1_DIV == 1u ? 1u : 2u) * BOARD_APB1_HZ &&
                  BOARD_APB1_TIMER_HZ % 1000000u == 0u,
              "APB1 timer clock");
static_assert(BOARD_VDD_MV >= 2700u && BOARD_FLASH_WAIT_STATES <= 7u &&
                  BOARD_HCLK_HZ <= 30000000u * (BOARD_FLASH_WAIT_STATES + 1u),
              "flash wait states too few for HCLK at VDD 2.7-3.6 V (RM0090 table 10)");

#if BOARD_LINK_USART == 1
#define LINK_USART_BASE       USART1_BASE
#define LINK_USART_IRQ        IRQ_USART1
#define LINK_USART_PCLK_HZ(b) ((b)->apb2_hz)
#elif BOARD_LINK_USART == 2
#define LINK_USART_BASE       USART2_BASE
#define LINK_USART_IRQ        IRQ_USART2
#define LINK_USART_PCLK_HZ(b) ((b)->apb1_hz)
#elif BOARD_LINK_USART == 3
#define LINK_USART_BASE       USART3_BASE
#define LINK_USART_IRQ        IRQ_USART3
#define LINK_USART_PCLK_HZ(b) ((b)->apb1_hz)
#else
#error "BOARD_LINK_USART must be 1, 2 or 3"
#endif

#define LINK_RX_BYTES      1024u
#define LINK_TX_BYTES      2048u
#define GAIN_SLOT_BYTES    FLASH_SECTOR_16K_BYTES
#define REPLAY_FLASH_BYTES FLASH_SECTOR_16K_BYTES
#define REPLAY_RAM_BYTES   512u
#define NOMINAL_CORE_HZ    168000000u
#define IRQ_PRIORITY       0x80u    /* SysTick and the link USART share it, so neither preempts the other */
#define SPIN_LIMIT         2000000u /* bounded waits on hardware flags (clock start, TXE) */
/* Watchdog. The LSI runs anywhere in 17..47 kHz (DS8626), so every timeout is computed for the
 * fastest LSI (it never fires earlier than stated) and lasts up to 47/17 = 2.8x longer on the
 * slowest. Flying: /32 and a reload of 74 = at least 51 ms (at most 141 ms) without a healthy
 * tick. Flash work (only while disarmed): /256, reload 184 = at least 1.0 s (at most 2.8 s),
 * more than a 16 KiB sector erase (500 ms max at x32, DS8626); the flash driver feeds it
 * between its steps. */
#define WDG_FLY_PR      3u /* /32 */
#define WDG_FLY_RLR     74u
#define WDG_FLASH_PR    6u /* /256 */
#define WDG_FLASH_RLR   184u
#define WDG_MAX_MISSED  5u /* a tick that missed more boundaries is not healthy: no feed */
#define WDG_UPDATE_SPIN 20000u

typedef struct {
    board_config_t cfg;
    board_info_t info;
    uint32_t apb1_timer_hz;
    pwm_ticks_t pwm_ticks; /* pulse_ns_to_ticks's fraction of apb1_timer_hz */
    uint32_t apb1_hz;
    uint32_t apb2_hz;
    uint32_t systick_reload;
    volatile uint64_t ticks; /* written by SysTick only */
    uint32_t ticks_seen;     /* tick loop's last observed tick */
    uint32_t tick_us;        /* 1e6 / tick_hz */
    bool hw_time;            /* TIM5 is the time base (silicon); else SysTick counts (emulator) */
    uint32_t tim5_last;      /* last TIM5 count seen, for the 64-bit extension */
    uint64_t tim5_high;      /* multiples of 2^32 us */
    bool wdg_running;
    bool wdg_flash_mode;
    volatile uint32_t link_rx_dropped;
    volatile bool link_rx_paused; /* the rx ring was full: the link's IRQ is off until the loop reads */
    uint32_t link_rx_pauses;      /* how often (in the board state a hang read-out dumps) */
    uint32_t pulse_ns;
    uint32_t neutral_compare; /* precomputed for the fault handler */
    board_ring_t link_rx;
    board_ring_t link_tx;
    uint8_t link_rx_store[LINK_RX_BYTES];
    uint8_t link_tx_store[LINK_TX_BYTES];
    uint8_t gain_ram[BOARD_GAIN_SLOT_COUNT][GAIN_SLOT_BYTES]; /* emulation fallback */
    uint8_t replay_ram[REPLAY_RAM_BYTES];                     /* emulation fallback */
    bool ready;
} board_stm32f4_state_t;

static board_stm32f4_state_t board_state;

static uint32_t irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static void irq_restore(uint32_t primask) { __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory"); }

static void nvic_enable_irq(uint32_t irq)
{
    NVIC_IPR_BYTE(irq) = (uint8_t)IRQ_PRIORITY;
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

/* ---------------------------------------------------------------- clocks */

/* Real silicon resets with HSI on and ready; an emulator whose RCC is unimplemented reads 0.
 * Deciding at run time keeps one ELF for both. */
static bool detect_emulator(void) { return (RCC_CR & RCC_CR_HSIRDY) == 0u; }

static bool wait_set(volatile uint32_t *reg, uint32_t mask)
{
    for (uint32_t i = 0; i < SPIN_LIMIT; i++) {
        if ((*reg & mask) == mask) {
            return true;
        }
    }
    return false;
}

/* SYSCLK from the PLL, fed by the board's crystal (HSE), or by the 16 MHz HSI with the same VCO
 * input when the crystal does not start; the PLL and bus dividers are the board profile's
 * (checked against the datasheet at build time). Flash wait states for HCLK at VDD >= 2.7 V
 * (the brown-out level guarantees it). With the crystal running, the clock security system is
 * on: if the crystal stops, the hardware falls back to HSI and raises the NMI (clock_fail). If
 * the PLL does not lock the board stays on the 16 MHz HSI with undivided buses. Every wait is
 * bounded. */
static void clock_setup(board_stm32f4_state_t *b)
{
    uint32_t pll_m = BOARD_PLL_M_HSI;
    uint32_t src_sel = 0u;
    bool hse = false;
    if (BOARD_HSE_BYPASS) {
        RCC_CR |= RCC_CR_HSEBYP; /* writable only while HSE is off (RM0090 7.3.1) */
    }
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY)) {
        pll_m = BOARD_PLL_M;
        src_sel = RCC_PLLCFGR_SRC_HSE;
        hse = true;
    } else {
        RCC_CR &= ~RCC_CR_HSEON;
        RCC_CR &= ~RCC_CR_HSEBYP;
    }
    b->info.clock_from_crystal = hse;
    RCC_PLLCFGR = pll_m | (BOARD_PLL_N << 6) | (((BOARD_PLL_P / 2u) - 1u) << 16) | src_sel | (BOARD_PLL_Q << 24);
    RCC_CR |= RCC_CR_PLLON;
    b->info.core_clock_hz = 16000000u;
    b->apb1_hz = b->apb2_hz = b->apb1_timer_hz = 16000000u;
    if (!wait_set(&RCC_CR, RCC_CR_PLLRDY)) {
        return;
    }
    /* Wait states up before the clock goes up; check they took (RM0090 3.5.1). */
    FLASH_ACR = BOARD_FLASH_WAIT_STATES | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    if ((FLASH_ACR & FLASH_ACR_LATENCY_MASK) != BOARD_FLASH_WAIT_STATES) {
        return;
    }
    RCC_CFGR = (BOARD_HPRE_BITS << RCC_CFGR_HPRE_SHIFT) | (BOARD_PPRE1_BITS << RCC_CFGR_PPRE1_SHIFT) |
        (BOARD_PPRE2_BITS << RCC_CFGR_PPRE2_SHIFT) | RCC_CFGR_SW_PLL;
    for (uint32_t i = 0; i < SPIN_LIMIT; i++) {
        if (((RCC_CFGR >> RCC_CFGR_SWS_SHIFT) & 3u) == RCC_CFGR_SW_PLL) {
            b->info.core_clock_hz = BOARD_HCLK_HZ;
            b->apb1_hz = BOARD_APB1_HZ;
            b->apb1_timer_hz = BOARD_APB1_TIMER_HZ;
            b->apb2_hz = BOARD_APB2_HZ;
            if (hse) {
                RCC_CR |= RCC_CR_CSSON;
            }
            return;
        }
    }
}

/* ---------------------------------------------------------------- GPIO */

static void gpio_set_af(uint32_t port_index, uint32_t pin, uint32_t af, bool pull_up)
{
    uint32_t port = GPIO_BASE(port_index);
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2u * pin))) | (GPIO_MODE_AF << (2u * pin));
    GPIO_OSPEEDR(port) |= 2u << (2u * pin);
    GPIO_PUPDR(port) = (GPIO_PUPDR(port) & ~(3u << (2u * pin))) | ((pull_up ? GPIO_PULL_UP : 0u) << (2u * pin));
    if (pin < 8u) {
        GPIO_AFRL(port) = (GPIO_AFRL(port) & ~(0xFu << (4u * pin))) | (af << (4u * pin));
    } else {
        uint32_t p = pin - 8u;
        GPIO_AFRH(port) = (GPIO_AFRH(port) & ~(0xFu << (4u * p))) | (af << (4u * p));
    }
}

static void led_set(bool on)
{
    if (BOARD_LED_PRESENT) {
        uint32_t port = GPIO_BASE(BOARD_LED_PORT);
        GPIO_MODER(port) =
            (GPIO_MODER(port) & ~(3u << (2u * BOARD_LED_PIN))) | (GPIO_MODE_OUTPUT << (2u * BOARD_LED_PIN));
        GPIO_BSRR(port) = 1u << (BOARD_LED_PIN + (on ? 0u : 16u));
    }
}

/* ---------------------------------------------------------------- encoders */

static void encoder_setup(uint32_t tim)
{
    TIM_CR1(tim) = 0u;
    TIM_SMCR(tim) = TIM_SMCR_SMS_ENCODER3;
    /* Both channels as inputs on their own pins, digital filter N=8 at the timer clock
     * (about 0.1 us) against edge ringing; non-inverted polarity. */
    TIM_CCMR1(tim) =
        TIM_CCMR1_CC1S_TI1 | (3u << TIM_CCMR1_IC1F_SHIFT) | TIM_CCMR1_CC2S_TI2 | (3u << TIM_CCMR1_IC2F_SHIFT);
    TIM_CCER(tim) = 0u;
    TIM_ARR(tim) = 0xFFFFu;
    TIM_CNT(tim) = 0u;
    TIM_CR1(tim) = TIM_CR1_CEN;
}

void board_read_encoder_counts(uint16_t counts[BOARD_ENC_COUNT])
{
    counts[BOARD_ENC_PLUNGE] = (uint16_t)TIM_CNT(TIM3_BASE);
    counts[BOARD_ENC_PITCH] = (uint16_t)TIM_CNT(TIM4_BASE);
}

/* ---------------------------------------------------------------- servo PWM */

/* Pulse in ns to TIM2 ticks, rounded to nearest: ticks = pulse_ns * f_tim / 1e9.
 * pulse_ns < 2^32 and f_tim <= 84e6 < 2^27, so the product fits in 64 bits. */
static uint32_t pulse_ns_to_ticks(board_stm32f4_state_t *b, uint32_t pulse_ns)
{
    return pwm_ticks(&b->pwm_ticks, b->apb1_timer_hz, pulse_ns); /* pwm_ticks.h: the same integer */
}

static bool frame_fits(const board_stm32f4_state_t *b, uint32_t frame_hz)
{
    return frame_hz >= BOARD_PWM_FRAME_MIN_HZ && frame_hz <= BOARD_PWM_FRAME_MAX_HZ &&
        (uint64_t)b->cfg.pulse_max_ns * frame_hz < 1000000000u;
}

static void pwm_setup(board_stm32f4_state_t *b)
{
    TIM_CR1(TIM2_BASE) = 0u;
    TIM_PSC(TIM2_BASE) = 0u;
    TIM_ARR(TIM2_BASE) = b->apb1_timer_hz / b->cfg.pwm_frame_hz - 1u;
    TIM_CCR1(TIM2_BASE) = b->neutral_compare;
    TIM_CCMR1(TIM2_BASE) = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE;
    TIM_CCER(TIM2_BASE) = TIM_CCER_CC1E;
    TIM_CR1(TIM2_BASE) = TIM_CR1_ARPE;
    TIM_EGR(TIM2_BASE) = TIM_EGR_UG; /* load ARR and CCR1 preloads before the first frame */
    TIM_CR1(TIM2_BASE) = TIM_CR1_ARPE | TIM_CR1_CEN;
}

int board_write_servo_pulse_ns(uint32_t pulse_ns)
{
    board_stm32f4_state_t *b = &board_state;
    int clamped = 0;
    if (pulse_ns < b->cfg.pulse_min_ns) {
        pulse_ns = b->cfg.pulse_min_ns;
        clamped = 1;
    } else if (pulse_ns > b->cfg.pulse_max_ns) {
        pulse_ns = b->cfg.pulse_max_ns;
        clamped = 1;
    }
    b->pulse_ns = pulse_ns;
    /* CCR1 is preloaded: the hardware takes the newest value at the next frame start. */
    TIM_CCR1(TIM2_BASE) = pulse_ns_to_ticks(b, pulse_ns);
    return clamped;
}

int board_set_pwm_frame_hz(uint32_t frame_hz)
{
    board_stm32f4_state_t *b = &board_state;
    if (!frame_fits(b, frame_hz)) {
        return -BOARD_ERR_ARG;
    }
    b->cfg.pwm_frame_hz = frame_hz;
    TIM_ARR(TIM2_BASE) = b->apb1_timer_hz / frame_hz - 1u; /* preloaded (ARPE) */
    return 0;
}

void board_stm32f4_read_pwm(board_stm32f4_pwm_t *pwm)
{
    pwm->compare_ticks = TIM_CCR1(TIM2_BASE);
    pwm->period_ticks = TIM_ARR(TIM2_BASE) + 1u;
    pwm->timer_clock_hz = board_state.apb1_timer_hz;
}

/* ---------------------------------------------------------------- link (USART1/2/3) */

/* Moves bytes from the tx ring into the data register while it is empty. Runs in the
 * USART1 and SysTick handlers (same priority) and in thread mode with IRQs masked, so the
 * ring always has one consumer at a time. Each contiguous run of the ring goes out in one
 * loop (the indices read once, the tail published once), not one ring call per byte. The SysTick call covers emulators that raise no
 * TXE interrupt; on silicon it sends at most one byte per tick there. */
static void link_tx_pump(board_stm32f4_state_t *b)
{
    const uint8_t *p;
    size_t n;
    /* at most twice: the run up to the end of the storage, then the wrapped rest */
    while ((n = board_ring_peek(&b->link_tx, &p)) != 0u) {
        size_t i = 0;
        while (i < n && (USART_SR(LINK_USART_BASE) & USART_SR_TXE) != 0u) {
            USART_DR(LINK_USART_BASE) = p[i++];
        }
        board_ring_skip(&b->link_tx, i);
        if (i < n) {
            break;
        }
    }
    if (n != 0u) {
        USART_CR1(LINK_USART_BASE) |= USART_CR1_TXEIE;
    } else {
        USART_CR1(LINK_USART_BASE) &= ~USART_CR1_TXEIE;
    }
}

/* A full rx ring: the received byte stays in the data register and the link's interrupt is
 * switched off in the NVIC until the loop has read from the ring (board_read_link_bytes). In
 * QEMU that is flow control: its USART takes no byte while one waits, so none is lost when the
 * loop falls behind (a first tick whose code QEMU translates while the ISR, already translated,
 * takes a 1.8 KB gain-entry burst at full speed overflowed the 1 KiB ring on a quiet host and
 * lost the tick's sensor frame: the emulated firmware went silent; the self-test's 5 KB echo
 * lost bytes the same way). In an emulator only, in every input mode: on silicon the bytes after
 * it would overrun uncounted, so there a full ring drops and counts each byte. */
static void link_rx_pause(board_stm32f4_state_t *b)
{
    NVIC_ICER(LINK_USART_IRQ / 32u) = 1u << (LINK_USART_IRQ % 32u);
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    b->link_rx_pauses++;
    b->link_rx_paused = true;
}

static void link_irq(board_stm32f4_state_t *b)
{
    uint32_t sr = USART_SR(LINK_USART_BASE);
    if ((sr & USART_SR_RXNE) != 0u && b->info.emulated && board_ring_free(&b->link_rx) == 0u) {
        link_rx_pause(b);
    } else if ((sr & (USART_SR_RXNE | USART_SR_ORE)) != 0u) {
        uint8_t byte = (uint8_t)USART_DR(LINK_USART_BASE); /* SR then DR read also clears ORE */
        if ((sr & USART_SR_ORE) != 0u || !board_ring_put_byte(&b->link_rx, byte)) {
            b->link_rx_dropped++;
        }
    }
    link_tx_pump(b);
}

/* Only the link's USART interrupt is enabled; the others are present so a stray IRQ is harmless. */
static void usart_irq(uint32_t base)
{
    if (base == LINK_USART_BASE) {
        link_irq(&board_state);
    } else {
        (void)USART_SR(base);
        (void)USART_DR(base);
    }
}

void USART1_IRQHandler(void) { usart_irq(USART1_BASE); }

void USART2_IRQHandler(void) { usart_irq(USART2_BASE); }

void USART3_IRQHandler(void) { usart_irq(USART3_BASE); }

static void link_setup(board_stm32f4_state_t *b)
{
    (void)board_ring_init(&b->link_rx, b->link_rx_store, LINK_RX_BYTES);
    (void)board_ring_init(&b->link_tx, b->link_tx_store, LINK_TX_BYTES);
    /* Oversampling by 16: BRR holds USARTDIV in 12.4 fixed point = f_pclk / baud, rounded. */
    USART_BRR(LINK_USART_BASE) = (LINK_USART_PCLK_HZ(b) + b->cfg.link_baud / 2u) / b->cfg.link_baud;
    USART_CR1(LINK_USART_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    nvic_enable_irq(LINK_USART_IRQ);
}

size_t board_read_link_bytes(uint8_t *buf, size_t cap)
{
    board_stm32f4_state_t *b = &board_state;
    size_t n = board_ring_get(&b->link_rx, buf, cap);
    /* paused only by the ISR, whose IRQ is then off: no other writer until it is on again */
    if (b->link_rx_paused && board_ring_free(&b->link_rx) != 0u) {
        b->link_rx_paused = false;
        NVIC_ISER(LINK_USART_IRQ / 32u) = 1u << (LINK_USART_IRQ % 32u);
    }
    return n;
}

/* One byte into the data register if it is empty. */
static inline bool link_tx_if_empty(uint8_t byte)
{
    if ((USART_SR(LINK_USART_BASE) & USART_SR_TXE) == 0u) {
        return false;
    }
    USART_DR(LINK_USART_BASE) = byte;
    return true;
}

/* With IRQs masked (the pump is the ring's only consumer): while the ring is empty, bytes go
 * straight into the data register as long as it is empty (on silicon one or two, the shift
 * register takes the first at once; in QEMU, whose UART sends each byte as it is written, all
 * of them), then the rest into the ring for the TXE interrupt. Four bytes a round (each still
 * waits for TXE): ~5 instructions a byte instead of ~8. */
size_t board_write_link_bytes(const uint8_t *buf, size_t len)
{
    board_stm32f4_state_t *b = &board_state;
    uint32_t primask = irq_save();
    const uint8_t *p = buf;
    const uint8_t *const end = buf + len;
    if (board_ring_used(&b->link_tx) == 0u) {
        while (end - p >= 4) {
            if (!link_tx_if_empty(p[0])) break;
            if (!link_tx_if_empty(p[1])) {
                p += 1;
                break;
            }
            if (!link_tx_if_empty(p[2])) {
                p += 2;
                break;
            }
            if (!link_tx_if_empty(p[3])) {
                p += 3;
                break;
            }
            p += 4;
        }
        while (p != end && link_tx_if_empty(*p)) {
            p++;
        }
    }
    size_t done = (size_t)(p - buf);
    done += board_ring_put(&b->link_tx, p, len - done);
    link_tx_pump(b);
    irq_restore(primask);
    return done;
}

void board_stm32f4_wait_link_rx(void)
{
    /* Masked check-then-sleep, as in board_wait_tick: a byte that lands between the check and
     * the WFI leaves its interrupt pending, and WFI wakes on a pending interrupt. */
    board_stm32f4_state_t *b = &board_state;
    uint32_t primask = irq_save();
    if (board_ring_used(&b->link_rx) == 0u && !b->link_rx_paused) {
        __asm__ volatile("wfi");
    }
    irq_restore(primask);
}

uint32_t board_get_link_rx_dropped(void) { return board_state.link_rx_dropped; }

/* Polled output for the exit and fault paths (IRQs off): flush the ring, then `text`. */
static void link_flush_polled(board_stm32f4_state_t *b, const char *text)
{
    uint8_t byte;
    bool ring_ok = b->ready;
    while (ring_ok && board_ring_get_byte(&b->link_tx, &byte)) {
        if (!wait_set(&USART_SR(LINK_USART_BASE), USART_SR_TXE)) {
            return;
        }
        USART_DR(LINK_USART_BASE) = byte;
    }
    for (const char *p = text; p != NULL && *p != '\0'; p++) {
        if (!wait_set(&USART_SR(LINK_USART_BASE), USART_SR_TXE)) {
            return;
        }
        USART_DR(LINK_USART_BASE) = (uint8_t)*p;
    }
    (void)wait_set(&USART_SR(LINK_USART_BASE), USART_SR_TC);
}

/* ---------------------------------------------------------------- tick */

void SysTick_Handler(void)
{
    board_stm32f4_state_t *b = &board_state;
    b->ticks = b->ticks + 1u;
    link_tx_pump(b);
}

static uint64_t read_ticks(uint32_t *cvr)
{
    uint64_t t1;
    uint64_t t2;
    uint32_t v;
    do {
        t1 = board_state.ticks;
        v = SYST_CVR;
        t2 = board_state.ticks;
    } while (t1 != t2);
    if (cvr != NULL) {
        *cvr = v;
    }
    return t1;
}

/* ---------------------------------------------------------------- watchdog */

static void wdg_wait_update(void)
{
    for (uint32_t i = 0; i < WDG_UPDATE_SPIN && (IWDG_SR & (IWDG_SR_PVU | IWDG_SR_RVU)) != 0u; i++) {}
}

/* New prescaler and reload, then a reload with them (RM0090 21.3: PR/RLR are write-protected
 * until KR = 0x5555; the update crosses into the LSI domain, hence the bounded waits). */
static void wdg_write(uint32_t pr, uint32_t rlr)
{
    wdg_wait_update();
    IWDG_KR = IWDG_KEY_ACCESS;
    IWDG_PR = pr;
    IWDG_RLR = rlr;
    wdg_wait_update();
    IWDG_KR = IWDG_KEY_RELOAD;
}

/* Once started the IWDG cannot be stopped (only a reset does). Not in emulation: QEMU models
 * no watchdog. A probe halting the core freezes it (DBGMCU), so debugging does not reset. */
static void wdg_start(board_stm32f4_state_t *b)
{
    if (b->info.emulated || b->wdg_running) {
        return;
    }
    DBGMCU_APB1_FZ |= DBGMCU_APB1_FZ_DBG_IWDG_STOP;
    RCC_CSR |= RCC_CSR_LSION;
    (void)wait_set(&RCC_CSR, RCC_CSR_LSIRDY);
    wdg_write(WDG_FLY_PR, WDG_FLY_RLR);
    IWDG_KR = IWDG_KEY_START;
    b->wdg_running = true;
}

static void wdg_feed(const board_stm32f4_state_t *b)
{
    if (b->wdg_running) {
        IWDG_KR = IWDG_KEY_RELOAD;
    }
}

/* Flash work (disarmed only): the long timeout, fed between steps; back to the flying one after. */
static void wdg_flash_begin(board_stm32f4_state_t *b)
{
    if (b->wdg_running && !b->wdg_flash_mode) {
        wdg_write(WDG_FLASH_PR, WDG_FLASH_RLR);
        b->wdg_flash_mode = true;
    }
    wdg_feed(b);
}

static void wdg_flash_end(board_stm32f4_state_t *b)
{
    if (b->wdg_flash_mode) {
        wdg_write(WDG_FLY_PR, WDG_FLY_RLR);
        b->wdg_flash_mode = false;
    }
}

/* ---------------------------------------------------------------- time base */

/* TIM5 counts microseconds (32 bits, wraps every 71.6 min); extended to 64 bits here. Only the
 * thread-mode loop calls it (every tick), far more often than once per wrap. */
static uint64_t hw_time_us(board_stm32f4_state_t *b)
{
    uint32_t now = TIM_CNT(TIM5_BASE);
    if (now < b->tim5_last) {
        b->tim5_high += (uint64_t)1u << 32;
    }
    b->tim5_last = now;
    return b->tim5_high + now;
}

/* Tick boundaries since board_init: from the µs counter on silicon (a CPU stall of any length
 * is counted in full), from SysTick interrupts in emulation (QEMU has no stall). */
static uint64_t tick_index(board_stm32f4_state_t *b)
{
    return b->hw_time ? hw_time_us(b) / b->tick_us : read_ticks(NULL);
}

/* The one place the watchdog is fed: a loop that comes back for its next tick, on time or
 * late by at most WDG_MAX_MISSED ticks. A hang (or a step much longer than a tick) feeds
 * nothing, and the IWDG resets the MCU after its timeout. The first healthy tick starts it. */
uint32_t board_wait_tick(void)
{
    board_stm32f4_state_t *b = &board_state;
    uint64_t now = tick_index(b);
    uint32_t missed = (uint32_t)now - b->ticks_seen;
    if (missed == 0u) {
        /* Masked check-then-sleep: WFI still wakes on the pending SysTick, so a tick that
         * lands between the check and the WFI is not slept through. SysTick fires a few cycles
         * after the µs counter crosses the boundary (it starts after it); should it ever be
         * seen first, the loop spins instead of sleeping until the counter agrees. */
        uint64_t systick_at_entry = b->ticks;
        for (;;) {
            uint32_t primask = irq_save();
            now = tick_index(b);
            if ((uint32_t)now != b->ticks_seen) {
                irq_restore(primask);
                break;
            }
            if (b->ticks == systick_at_entry) {
                __asm__ volatile("wfi");
            }
            irq_restore(primask);
        }
    }
    b->ticks_seen = (uint32_t)now;
    if (missed <= WDG_MAX_MISSED) {
        wdg_start(b);
        wdg_feed(b);
    }
    return missed;
}

uint32_t board_get_tick_count(void) { return (uint32_t)tick_index(&board_state); }

/* Silicon: the TIM5 µs counter. Emulation: ticks * (reload+1) + elapsed cycles in the current
 * period, divided by cycles per µs (the core clock is a whole number of MHz). */
uint64_t board_get_time_us(void)
{
    board_stm32f4_state_t *b = &board_state;
    if (b->hw_time) {
        return hw_time_us(b);
    }
    uint32_t cvr;
    uint64_t ticks = read_ticks(&cvr);
    uint64_t cycles = ticks * ((uint64_t)b->systick_reload + 1u) + (b->systick_reload - cvr);
    return cycles / (b->info.core_clock_hz / 1000000u);
}

static void tick_setup(board_stm32f4_state_t *b)
{
    b->systick_reload = b->info.core_clock_hz / b->cfg.tick_hz - 1u;
    SYST_CSR = 0u;
    SYST_RVR = b->systick_reload;
    SYST_CVR = 0u;
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu) | (IRQ_PRIORITY << 24);
    b->ticks = 0u;
    b->ticks_seen = 0u;
    b->tick_us = 1000000u / b->cfg.tick_hz;
    b->hw_time = !b->info.emulated;
    if (b->hw_time) {
        /* Started before SysTick, so each SysTick interrupt comes just after its boundary. */
        TIM_CR1(TIM5_BASE) = 0u;
        TIM_PSC(TIM5_BASE) = b->apb1_timer_hz / 1000000u - 1u;
        TIM_ARR(TIM5_BASE) = 0xFFFFFFFFu;
        TIM_EGR(TIM5_BASE) = TIM_EGR_UG; /* loads PSC, clears CNT */
        TIM_CNT(TIM5_BASE) = 0u;
        b->tim5_last = 0u;
        b->tim5_high = 0u;
        TIM_CR1(TIM5_BASE) = TIM_CR1_CEN;
    }
    if (b->cfg.input_mode == BOARD_INPUT_HIL) {
        /* HIL: the sensor frames are the tick, so SysTick stays off (board time and the tick
         * count stay 0; board_wait_tick must not be called). Under QEMU -icount sleep=off an
         * idle guest with a live SysTick spins through virtual milliseconds while it waits for
         * the next frame; without a timer the guest sleeps until the USART interrupt. */
        return;
    }
    SYST_CSR = SYST_CSR_ENABLE | SYST_CSR_TICKINT | SYST_CSR_CLKSOURCE;
}

/* ---------------------------------------------------------------- gain slots */

static uint8_t *gain_slot_base(board_stm32f4_state_t *b, board_gain_slot_t slot)
{
    if (!b->info.gain_flash) {
        return b->gain_ram[slot];
    }
    return (uint8_t *)(uintptr_t)(slot == BOARD_GAIN_SLOT_A ? BOARD_GAIN_SLOT_A_ADDR : BOARD_GAIN_SLOT_B_ADDR);
}

static bool gain_range_ok(board_gain_slot_t slot, uint32_t offset, uint32_t len)
{
    return (unsigned)slot < BOARD_GAIN_SLOT_COUNT && offset <= GAIN_SLOT_BYTES && len <= GAIN_SLOT_BYTES - offset;
}

uint32_t board_get_gain_slot_bytes(void) { return GAIN_SLOT_BYTES; }

int board_read_gain_slot(board_gain_slot_t slot, uint32_t offset, uint8_t *buf, uint32_t len)
{
    if (!gain_range_ok(slot, offset, len) || (buf == NULL && len != 0u)) {
        return -BOARD_ERR_ARG;
    }
    if (len != 0u) {
        memcpy(buf, gain_slot_base(&board_state, slot) + offset, len);
    }
    return 0;
}

static void flash_unlock(void)
{
    if ((FLASH_CR & FLASH_CR_LOCK) != 0u) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
}

/* Waits for the controller, returns 0 or -BOARD_ERR_FLASH; clears the sticky error bits. */
static int flash_wait(void)
{
    while ((FLASH_SR & FLASH_SR_BSY) != 0u) {}
    uint32_t sr = FLASH_SR;
    FLASH_SR = sr & (FLASH_SR_ERRORS | FLASH_SR_EOP);
    return (sr & FLASH_SR_ERRORS) != 0u ? -BOARD_ERR_FLASH : 0;
}

/* The data cache may hold the old contents of a sector we just changed. */
static void flash_flush_caches(void)
{
    uint32_t acr = FLASH_ACR;
    FLASH_ACR = acr & ~(FLASH_ACR_DCEN | FLASH_ACR_ICEN);
    FLASH_ACR = (acr & ~(FLASH_ACR_DCEN | FLASH_ACR_ICEN)) | FLASH_ACR_DCRST | FLASH_ACR_ICRST;
    FLASH_ACR = acr;
}

/* Erase one 16 KiB sector (1, 2 or 3) at `base` and check it reads erased. The CPU stalls on
 * flash fetches while the sector erases (about 0.25 s typical, 0.5 s max for 16 KiB at x32);
 * the PWM keeps running from its registers meanwhile, the link's bytes that arrive meanwhile
 * are lost (no interrupt runs), and TIM5 counts the stall, so the next board_wait_tick()
 * reports it as missed ticks. The watchdog is on its long timeout meanwhile. Disarmed only
 * (the core refuses SAVE_GAINS while armed and the replay store never erases while armed). */
static int flash_erase_sector16(uint32_t sector, const uint8_t *base)
{
    board_stm32f4_state_t *b = &board_state;
    wdg_flash_begin(b);
    flash_unlock();
    int rc = flash_wait();
    FLASH_CR = FLASH_CR_SER | (sector << FLASH_CR_SNB_SHIFT) | FLASH_CR_PSIZE_X32;
    FLASH_CR |= FLASH_CR_STRT;
    if (rc == 0) {
        rc = flash_wait();
    } else {
        (void)flash_wait();
    }
    FLASH_CR = FLASH_CR_LOCK;
    flash_flush_caches();
    wdg_feed(b);
    for (uint32_t i = 0; rc == 0 && i < FLASH_SECTOR_16K_BYTES; i++) {
        if (base[i] != 0xFFu) {
            rc = -BOARD_ERR_FLASH;
        }
    }
    wdg_flash_end(b);
    return rc;
}

int board_erase_gain_slot(board_gain_slot_t slot)
{
    board_stm32f4_state_t *b = &board_state;
    if ((unsigned)slot >= BOARD_GAIN_SLOT_COUNT) {
        return -BOARD_ERR_ARG;
    }
    if (!b->info.gain_flash) {
        memset(b->gain_ram[slot], 0xFF, GAIN_SLOT_BYTES);
        return 0;
    }
    return flash_erase_sector16(slot == BOARD_GAIN_SLOT_A ? BOARD_GAIN_SLOT_A_SECTOR : BOARD_GAIN_SLOT_B_SECTOR,
                                gain_slot_base(b, slot));
}

/* Program len bytes at dst, which must all be erased (0xFF): flash when the board has it, else
 * the RAM copy (emulation). Word programming (PSIZE x32: a quarter of the byte-wise stall,
 * 16 us typical / 100 us max per word) where dst and len are multiples of 4, else byte
 * programming (x8). x32 needs VDD 2.7..3.6 V, which the board profile requires and the
 * brown-out level 3 enforces (the MCU is held in reset below ~2.8 V). Read back and compared
 * after programming; the watchdog is fed every 256 words. */
static int program_erased(board_stm32f4_state_t *b, uint8_t *dst, const uint8_t *buf, uint32_t len, bool words)
{
    for (uint32_t i = 0; i < len; i++) {
        if (dst[i] != 0xFFu) {
            return -BOARD_ERR_NOT_ERASED;
        }
    }
    if (!b->info.gain_flash) {
        memcpy(dst, buf, len);
        return 0;
    }
    words = words && ((uintptr_t)dst % 4u) == 0u && (len % 4u) == 0u;
    wdg_flash_begin(b);
    flash_unlock();
    int rc = flash_wait();
    FLASH_CR = FLASH_CR_PG | (words ? FLASH_CR_PSIZE_X32 : FLASH_CR_PSIZE_X8);
    for (uint32_t i = 0; rc == 0 && i < len; i += words ? 4u : 1u) {
        if (words) {
            *(volatile uint32_t *)(uintptr_t)&dst[i] = (uint32_t)buf[i] | (uint32_t)buf[i + 1u] << 8 |
                (uint32_t)buf[i + 2u] << 16 | (uint32_t)buf[i + 3u] << 24;
        } else {
            *(volatile uint8_t *)&dst[i] = buf[i];
        }
        rc = flash_wait();
        if ((i & 0x3FFu) == 0u) {
            wdg_feed(b);
        }
    }
    FLASH_CR = FLASH_CR_LOCK;
    flash_flush_caches();
    if (rc == 0 && memcmp(dst, buf, len) != 0) {
        rc = -BOARD_ERR_FLASH;
    }
    wdg_flash_end(b);
    return rc;
}

int board_write_gain_slot(board_gain_slot_t slot, uint32_t offset, const uint8_t *buf, uint32_t len)
{
    board_stm32f4_state_t *b = &board_state;
    if (!gain_range_ok(slot, offset, len) || (buf == NULL && len != 0u)) {
        return -BOARD_ERR_ARG;
    }
    return program_erased(b, gain_slot_base(b, slot) + offset, buf, len, true);
}

/* ---------------------------------------------------------------- replay region */

static uint8_t *replay_base(board_stm32f4_state_t *b)
{
    return b->info.gain_flash ? (uint8_t *)(uintptr_t)BOARD_REPLAY_ADDR : b->replay_ram;
}

uint32_t board_get_replay_region_bytes(void)
{
    return board_state.info.gain_flash ? REPLAY_FLASH_BYTES : REPLAY_RAM_BYTES;
}

static bool replay_range_ok(uint32_t offset, uint32_t len)
{
    uint32_t size = board_get_replay_region_bytes();
    return offset <= size && len <= size - offset;
}

int board_read_replay_region(uint32_t offset, uint8_t *buf, uint32_t len)
{
    if (!replay_range_ok(offset, len) || (buf == NULL && len != 0u)) {
        return -BOARD_ERR_ARG;
    }
    if (len != 0u) {
        memcpy(buf, replay_base(&board_state) + offset, len);
    }
    return 0;
}

int board_erase_replay_region(void)
{
    board_stm32f4_state_t *b = &board_state;
    if (!b->info.gain_flash) {
        memset(b->replay_ram, 0xFF, sizeof b->replay_ram);
        return 0;
    }
    return flash_erase_sector16(BOARD_REPLAY_SECTOR, replay_base(b));
}

/* Word programming for the 16-byte floor records: 4 words of ~16 us each (100 us max). The
 * replay store writes only while disarmed (firmware/core/replay_store.h). */
int board_write_replay_region(uint32_t offset, const uint8_t *buf, uint32_t len)
{
    board_stm32f4_state_t *b = &board_state;
    if (!replay_range_ok(offset, len) || (buf == NULL && len != 0u)) {
        return -BOARD_ERR_ARG;
    }
    return program_erased(b, replay_base(b) + offset, buf, len, true);
}

/* ---------------------------------------------------------------- init, info, exit */

static int config_check(const board_config_t *cfg)
{
    if ((unsigned)cfg->input_mode >= BOARD_INPUT_COUNT || cfg->tick_hz < 100u || cfg->tick_hz > 10000u ||
        cfg->link_baud == 0u || cfg->pulse_min_ns > cfg->pulse_neutral_ns ||
        cfg->pulse_neutral_ns > cfg->pulse_max_ns || cfg->pulse_min_ns == 0u || 1000000u % cfg->tick_hz != 0u) {
        return -BOARD_ERR_ARG;
    }
    return 0;
}

/* Brown-out reset at level 3 (VBOR3, about 2.8 V; DS8626): below it the MCU is held in reset,
 * so 5 wait states at 168 MHz and x32 flash programming never run outside 2.7-3.6 V. The level
 * lives in the option bytes: written once per board (its first boot with this firmware, at
 * init, disarmed: one short flash stall), read back every boot into board_info_t.bor_level3. */
static void bor_setup(board_stm32f4_state_t *b)
{
    if ((FLASH_OPTCR & FLASH_OPTCR_BOR_LEV_MASK) != FLASH_OPTCR_BOR_LEVEL3) {
        if ((FLASH_OPTCR & FLASH_OPTCR_OPTLOCK) != 0u) {
            FLASH_OPTKEYR = FLASH_OPTKEY1;
            FLASH_OPTKEYR = FLASH_OPTKEY2;
        }
        (void)flash_wait();
        FLASH_OPTCR = (FLASH_OPTCR & ~FLASH_OPTCR_BOR_LEV_MASK) | FLASH_OPTCR_BOR_LEVEL3;
        FLASH_OPTCR |= FLASH_OPTCR_OPTSTRT;
        (void)flash_wait();
        FLASH_OPTCR |= FLASH_OPTCR_OPTLOCK;
    }
    b->info.bor_level3 = (FLASH_OPTCR & FLASH_OPTCR_BOR_LEV_MASK) == FLASH_OPTCR_BOR_LEVEL3;
}

int board_init(const board_config_t *cfg)
{
    board_stm32f4_state_t *b = &board_state;
    if (cfg == NULL || config_check(cfg) != 0) {
        return -BOARD_ERR_ARG;
    }
    /* BOARD_INPUT_HIL: the board runs as in encoder mode but without SysTick (tick_setup); main's
     * link glue takes the counts of each hil_sensor_t on the USART1 link as one tick and
     * answers it with a hil_actuator_t (main.c, README "HIL"). */
    b->cfg = *cfg;
    b->info.emulated = detect_emulator();
    b->info.gain_flash = !b->info.emulated;
    b->info.gain_slot_bytes = GAIN_SLOT_BYTES;
    if (b->info.emulated) {
        /* No clock tree to program: the emulator runs the core (and SysTick) at 168 MHz. */
        b->info.core_clock_hz = NOMINAL_CORE_HZ;
        b->apb1_hz = NOMINAL_CORE_HZ / 4u;
        b->apb1_timer_hz = NOMINAL_CORE_HZ / 2u;
        b->apb2_hz = NOMINAL_CORE_HZ / 2u;
        memset(b->gain_ram, 0xFF, sizeof b->gain_ram);
        memset(b->replay_ram, 0xFF, sizeof b->replay_ram);
    } else {
        /* Why the last reset happened (watchdog, brown-out, pin, power-on, software), then clear. */
        b->info.reset_flags = RCC_CSR & RCC_CSR_RESET_FLAGS;
        RCC_CSR |= RCC_CSR_RMVF;
        bor_setup(b);
        clock_setup(b);
    }
    if (!frame_fits(b, cfg->pwm_frame_hz) || b->info.core_clock_hz / cfg->tick_hz - 1u > 0xFFFFFFu) {
        return -BOARD_ERR_ARG;
    }
    uint32_t pclk = LINK_USART_PCLK_HZ(b);
    uint32_t brr = (pclk + cfg->link_baud / 2u) / cfg->link_baud;
    uint64_t actual = (uint64_t)brr * cfg->link_baud;
    uint64_t err = actual > pclk ? actual - pclk : pclk - actual;
    if (brr < 16u || err * 50u > pclk) { /* USARTDIV >= 1 and the baud within 2 % */
        return -BOARD_ERR_ARG;
    }
    RCC_AHB1ENR |= BOARD_GPIO_PORT_MASK;
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM4EN | RCC_APB1ENR_TIM5EN |
        (BOARD_LINK_USART == 2 ? RCC_APB1ENR_USART2EN : 0u) | (BOARD_LINK_USART == 3 ? RCC_APB1ENR_USART3EN : 0u);
    RCC_APB2ENR |= BOARD_LINK_USART == 1 ? RCC_APB2ENR_USART1EN : 0u;
    __asm__ volatile("dsb" ::: "memory"); /* clock enable takes effect before register access */

    /* Servo: from reset until here the pin is a floating input (no pulses); from here on it
     * sends neutral pulses until the core commands otherwise. */
    b->pulse_ns = cfg->pulse_neutral_ns;
    b->neutral_compare = pulse_ns_to_ticks(b, cfg->pulse_neutral_ns);
    pwm_setup(b);
    gpio_set_af(BOARD_PIN_SERVO_PWM_PORT, BOARD_PIN_SERVO_PWM_PIN, BOARD_PIN_SERVO_PWM_AF, false);

    encoder_setup(TIM3_BASE);
    encoder_setup(TIM4_BASE);
    gpio_set_af(BOARD_PIN_ENC_PLUNGE_A_PORT, BOARD_PIN_ENC_PLUNGE_A_PIN, BOARD_PIN_ENC_PLUNGE_A_AF, true);
    gpio_set_af(BOARD_PIN_ENC_PLUNGE_B_PORT, BOARD_PIN_ENC_PLUNGE_B_PIN, BOARD_PIN_ENC_PLUNGE_B_AF, true);
    gpio_set_af(BOARD_PIN_ENC_PITCH_A_PORT, BOARD_PIN_ENC_PITCH_A_PIN, BOARD_PIN_ENC_PITCH_A_AF, true);
    gpio_set_af(BOARD_PIN_ENC_PITCH_B_PORT, BOARD_PIN_ENC_PITCH_B_PIN, BOARD_PIN_ENC_PITCH_B_AF, true);

    link_setup(b);
    gpio_set_af(BOARD_PIN_LINK_TX_PORT, BOARD_PIN_LINK_TX_PIN, BOARD_PIN_LINK_TX_AF, false);
    gpio_set_af(BOARD_PIN_LINK_RX_PORT, BOARD_PIN_LINK_RX_PIN, BOARD_PIN_LINK_RX_AF, true);

    b->link_rx_dropped = 0u;
    b->ready = true;
    tick_setup(b);
    led_set(true);
    return 0;
}

void board_get_info(board_info_t *info) { *info = board_state.info; }

static void servo_neutral_now(const board_stm32f4_state_t *b) { TIM_CCR1(TIM2_BASE) = b->neutral_compare; }

bool board_stm32f4_detect_emulator(void) { return detect_emulator(); }

static bool board_emulated_now(void)
{
    /* Ask the hardware again rather than trust RAM that a fault may have corrupted. */
    return detect_emulator();
}

_Noreturn static void park(int code)
{
    if (board_emulated_now()) {
        semihost_exit(code);
    }
    for (;;) {
        __asm__ volatile("wfi"); /* PWM keeps sending neutral pulses from its registers */
    }
}

/* Clock security: the crystal stopped and the hardware switched SYSCLK to the 16 MHz HSI. Every
 * timer and baud rate is now wrong by the clock ratio, so a "neutral" compare would not be
 * neutral: the servo output stops (no pulses) and the board parks; the watchdog (if the loop
 * had started it) resets the MCU, and the next boot runs its PLL from the HSI. */
void NMI_Handler(void)
{
    (void)irq_save();
    if ((RCC_CIR & RCC_CIR_CSSF) != 0u) {
        RCC_CIR |= RCC_CIR_CSSC;
    }
    TIM_CCER(TIM2_BASE) = 0u;
    led_set(false);
    park(BOARD_EXIT_FATAL);
}

_Noreturn void board_exit(int code)
{
    board_stm32f4_state_t *b = &board_state;
    (void)irq_save();
    servo_neutral_now(b);
    link_flush_polled(b, NULL);
    park(code);
}

_Noreturn void board_fatal(const char *reason)
{
    board_stm32f4_state_t *b = &board_state;
    (void)irq_save();
    servo_neutral_now(b);
    led_set(false);
    link_flush_polled(b, "\nFATAL ");
    link_flush_polled(b, reason);
    link_flush_polled(b, "\n");
    park(BOARD_EXIT_FATAL);
}

static void hex32(char *out, uint32_t v)
{
    for (int i = 7; i >= 0; i--) {
        out[i] = "0123456789abcdef"[v & 0xFu];
        v >>= 4;
    }
}

_Noreturn void board_stm32f4_fault(const uint32_t *frame)
{
    board_stm32f4_state_t *b = &board_state;
    (void)irq_save();
    /* First the servo: a neutral compare value needs no working RAM beyond one word. If the
     * board never initialised, the timer is not running and the servo gets no pulses. */
    servo_neutral_now(b);
    char line[] = "\nHARDFAULT pc=00000000 cfsr=00000000 hfsr=00000000 ccr1=00000000\n";
    hex32(&line[14], frame[6]);
    hex32(&line[28], SCB_CFSR);
    hex32(&line[42], SCB_HFSR);
    hex32(&line[56], TIM_CCR1(TIM2_BASE));
    b->ready = false; /* do not trust the tx ring: print the line only */
    link_flush_polled(b, line);
    park(BOARD_EXIT_HARDFAULT);
}
