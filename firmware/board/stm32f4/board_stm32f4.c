/* board_stm32f4.c: board.h on an STM32F405 at register level: clocks, encoder timers, servo PWM, USART link, SysTick tick, flash gain slots and replay region, fault exit. */
#include "board_stm32f4.h"

#include <string.h>

#include "board_ring.h"
#include "semihost.h"
#include "stm32f405_regs.h"

/*
 * Resources
 *   plunge encoder  TIM3 CH1/CH2 on PA6/PA7 (AF2), encoder mode 3 (x4)
 *   pitch encoder   TIM4 CH1/CH2 on PB6/PB7 (AF2)
 *   servo PWM       TIM2 CH1 on PA5 (AF1), 32-bit, no prescaler: 1 tick = 1/84 MHz = 11.9 ns
 *   link            USART1 TX/RX on PA9/PA10 (AF7), RXNE/TXE interrupts into ring buffers
 *   tick            SysTick from the core clock
 *   gain slots      flash sectors 1 and 2 (16 KiB each); RAM in emulation
 *   replay region   flash sector 3 (16 KiB, 1024 floor records); 512 B of RAM in emulation (the
 *                   RAM left beside the gain slots' copies; lost at reset like any RAM)
 * The board state is one file-scope struct: interrupt handlers have no other way to reach
 * it. It is private to this file; the portable core never sees it.
 */

#define LINK_RX_BYTES 1024u
#define LINK_TX_BYTES 2048u
#define GAIN_SLOT_BYTES FLASH_SECTOR_16K_BYTES
#define REPLAY_FLASH_BYTES FLASH_SECTOR_16K_BYTES
#define REPLAY_RAM_BYTES 512u
#define REPLAY_SECTOR 3u
#define NOMINAL_CORE_HZ 168000000u
#define IRQ_PRIORITY 0x80u /* SysTick and USART1 share it, so neither preempts the other */
#define SPIN_LIMIT 2000000u   /* bounded waits on hardware flags (clock start, TXE) */

typedef struct {
    board_config_t cfg;
    board_info_t info;
    uint32_t apb1_timer_hz;
    uint32_t apb1_hz;
    uint32_t apb2_hz;
    uint32_t systick_reload;
    volatile uint64_t ticks; /* written by SysTick only */
    uint32_t ticks_seen;     /* tick loop's last observed tick */
    volatile uint32_t link_rx_dropped;
    uint32_t pulse_ns;
    uint32_t neutral_compare; /* precomputed for the fault handler */
    board_ring_t link_rx;
    board_ring_t link_tx;
    uint8_t link_rx_store[LINK_RX_BYTES];
    uint8_t link_tx_store[LINK_TX_BYTES];
    uint8_t gain_ram[BOARD_GAIN_SLOT_COUNT][GAIN_SLOT_BYTES]; /* emulation fallback */
    uint8_t replay_ram[REPLAY_RAM_BYTES];                       /* emulation fallback */
    bool ready;
} board_stm32f4_state_t;

static board_stm32f4_state_t board_state;

static uint32_t irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static void irq_restore(uint32_t primask)
{
    __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}

static void nvic_enable_irq(uint32_t irq)
{
    NVIC_IPR_BYTE(irq) = (uint8_t)IRQ_PRIORITY;
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

/* ---------------------------------------------------------------- clocks */

/* Real silicon resets with HSI on and ready; an emulator whose RCC is unimplemented reads 0.
 * Deciding at run time keeps one ELF for both. */
static bool detect_emulator(void)
{
    return (RCC_CR & RCC_CR_HSIRDY) == 0u;
}

static bool wait_set(volatile uint32_t *reg, uint32_t mask)
{
    for (uint32_t i = 0; i < SPIN_LIMIT; i++) {
        if ((*reg & mask) == mask) {
            return true;
        }
    }
    return false;
}

/* 168 MHz from HSE (or HSI when there is no crystal or it does not start): PLL input 1 MHz,
 * VCO 336 MHz, SYSCLK = VCO/2, 48 MHz = VCO/7; AHB /1, APB1 /4 (42 MHz, timers 84 MHz),
 * APB2 /2 (84 MHz). 5 flash wait states at 3.3 V. If the PLL does not lock the board stays on
 * the 16 MHz HSI with undivided buses. Every wait is bounded. */
static void clock_setup(board_stm32f4_state_t *b)
{
    uint32_t src_hz = 16000000u;
    uint32_t src_sel = 0u;
    if (b->cfg.hse_hz != 0u) {
        RCC_CR |= RCC_CR_HSEON;
        if (wait_set(&RCC_CR, RCC_CR_HSERDY)) {
            src_hz = b->cfg.hse_hz;
            src_sel = RCC_PLLCFGR_SRC_HSE;
        } else {
            RCC_CR &= ~RCC_CR_HSEON;
        }
    }
    uint32_t pll_m = src_hz / 1000000u;
    RCC_PLLCFGR = pll_m | (336u << 6) | (0u << 16) /* P=2 */ | src_sel | (7u << 24);
    RCC_CR |= RCC_CR_PLLON;
    b->info.core_clock_hz = 16000000u;
    b->apb1_hz = b->apb2_hz = b->apb1_timer_hz = 16000000u;
    if (!wait_set(&RCC_CR, RCC_CR_PLLRDY)) {
        return;
    }
    FLASH_ACR = FLASH_ACR_LATENCY_5WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    RCC_CFGR = RCC_CFGR_HPRE_DIV1 | RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2 | RCC_CFGR_SW_PLL;
    for (uint32_t i = 0; i < SPIN_LIMIT; i++) {
        if (((RCC_CFGR >> RCC_CFGR_SWS_SHIFT) & 3u) == RCC_CFGR_SW_PLL) {
            b->info.core_clock_hz = 168000000u;
            b->apb1_hz = 42000000u;
            b->apb1_timer_hz = 84000000u;
            b->apb2_hz = 84000000u;
            return;
        }
    }
}

/* ---------------------------------------------------------------- GPIO */

static void gpio_set_af(uint32_t port, uint32_t pin, uint32_t af, bool pull_up)
{
    GPIO_MODER(port) = (GPIO_MODER(port) & ~(3u << (2u * pin))) | (GPIO_MODE_AF << (2u * pin));
    GPIO_OSPEEDR(port) |= 2u << (2u * pin);
    GPIO_PUPDR(port) = (GPIO_PUPDR(port) & ~(3u << (2u * pin))) |
                       ((pull_up ? GPIO_PULL_UP : 0u) << (2u * pin));
    if (pin < 8u) {
        GPIO_AFRL(port) = (GPIO_AFRL(port) & ~(0xFu << (4u * pin))) | (af << (4u * pin));
    } else {
        uint32_t p = pin - 8u;
        GPIO_AFRH(port) = (GPIO_AFRH(port) & ~(0xFu << (4u * p))) | (af << (4u * p));
    }
}

/* ---------------------------------------------------------------- encoders */

static void encoder_setup(uint32_t tim)
{
    TIM_CR1(tim) = 0u;
    TIM_SMCR(tim) = TIM_SMCR_SMS_ENCODER3;
    /* Both channels as inputs on their own pins, digital filter N=8 at the timer clock
     * (about 0.1 us) against edge ringing; non-inverted polarity. */
    TIM_CCMR1(tim) = TIM_CCMR1_CC1S_TI1 | (3u << TIM_CCMR1_IC1F_SHIFT) | TIM_CCMR1_CC2S_TI2 |
                     (3u << TIM_CCMR1_IC2F_SHIFT);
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
static uint32_t pulse_ns_to_ticks(const board_stm32f4_state_t *b, uint32_t pulse_ns)
{
    uint64_t num = (uint64_t)pulse_ns * b->apb1_timer_hz + 500000000u;
    return (uint32_t)(num / 1000000000u);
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

/* ---------------------------------------------------------------- link (USART1) */

/* Moves bytes from the tx ring into the data register while it is empty. Runs in the
 * USART1 and SysTick handlers (same priority) and in thread mode with IRQs masked, so the
 * ring always has one consumer at a time. The SysTick call covers emulators that raise no
 * TXE interrupt; on silicon it sends at most one byte per tick there. */
static void link_tx_pump(board_stm32f4_state_t *b)
{
    uint8_t byte;
    while ((USART_SR(USART1_BASE) & USART_SR_TXE) != 0u && board_ring_get_byte(&b->link_tx, &byte)) {
        USART_DR(USART1_BASE) = byte;
    }
    if (board_ring_used(&b->link_tx) != 0u) {
        USART_CR1(USART1_BASE) |= USART_CR1_TXEIE;
    } else {
        USART_CR1(USART1_BASE) &= ~USART_CR1_TXEIE;
    }
}

void USART1_IRQHandler(void)
{
    board_stm32f4_state_t *b = &board_state;
    uint32_t sr = USART_SR(USART1_BASE);
    if ((sr & (USART_SR_RXNE | USART_SR_ORE)) != 0u) {
        uint8_t byte = (uint8_t)USART_DR(USART1_BASE); /* SR then DR read also clears ORE */
        if ((sr & USART_SR_ORE) != 0u || !board_ring_put_byte(&b->link_rx, byte)) {
            b->link_rx_dropped++;
        }
    }
    link_tx_pump(b);
}

void USART2_IRQHandler(void)
{
    /* Never enabled (HIL frames travel on the USART1 link); present so a stray IRQ is harmless. */
    (void)USART_SR(USART2_BASE);
    (void)USART_DR(USART2_BASE);
}

static void link_setup(board_stm32f4_state_t *b)
{
    (void)board_ring_init(&b->link_rx, b->link_rx_store, LINK_RX_BYTES);
    (void)board_ring_init(&b->link_tx, b->link_tx_store, LINK_TX_BYTES);
    /* Oversampling by 16: BRR holds USARTDIV in 12.4 fixed point = f_pclk / baud, rounded. */
    USART_BRR(USART1_BASE) = (b->apb2_hz + b->cfg.link_baud / 2u) / b->cfg.link_baud;
    USART_CR1(USART1_BASE) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    nvic_enable_irq(IRQ_USART1);
}

size_t board_read_link_bytes(uint8_t *buf, size_t cap)
{
    return board_ring_get(&board_state.link_rx, buf, cap);
}

size_t board_write_link_bytes(const uint8_t *buf, size_t len)
{
    board_stm32f4_state_t *b = &board_state;
    size_t n = board_ring_put(&b->link_tx, buf, len);
    uint32_t primask = irq_save();
    link_tx_pump(b);
    irq_restore(primask);
    return n;
}

void board_stm32f4_wait_link_rx(void)
{
    /* Masked check-then-sleep, as in board_wait_tick: a byte that lands between the check and
     * the WFI leaves its interrupt pending, and WFI wakes on a pending interrupt. */
    board_stm32f4_state_t *b = &board_state;
    uint32_t primask = irq_save();
    if (board_ring_used(&b->link_rx) == 0u) {
        __asm__ volatile("wfi");
    }
    irq_restore(primask);
}

uint32_t board_get_link_rx_dropped(void)
{
    return board_state.link_rx_dropped;
}

/* Polled output for the exit and fault paths (IRQs off): flush the ring, then `text`. */
static void link_flush_polled(board_stm32f4_state_t *b, const char *text)
{
    uint8_t byte;
    bool ring_ok = b->ready;
    while (ring_ok && board_ring_get_byte(&b->link_tx, &byte)) {
        if (!wait_set(&USART_SR(USART1_BASE), USART_SR_TXE)) {
            return;
        }
        USART_DR(USART1_BASE) = byte;
    }
    for (const char *p = text; p != NULL && *p != '\0'; p++) {
        if (!wait_set(&USART_SR(USART1_BASE), USART_SR_TXE)) {
            return;
        }
        USART_DR(USART1_BASE) = (uint8_t)*p;
    }
    (void)wait_set(&USART_SR(USART1_BASE), USART_SR_TC);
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

uint32_t board_wait_tick(void)
{
    board_stm32f4_state_t *b = &board_state;
    uint32_t now = (uint32_t)read_ticks(NULL);
    uint32_t missed = now - b->ticks_seen;
    if (missed == 0u) {
        /* Masked check-then-sleep: WFI still wakes on the pending SysTick, so a tick that
         * lands between the check and the WFI is not slept through. */
        for (;;) {
            uint32_t primask = irq_save();
            now = (uint32_t)b->ticks;
            if (now != b->ticks_seen) {
                irq_restore(primask);
                break;
            }
            __asm__ volatile("wfi");
            irq_restore(primask);
        }
    }
    b->ticks_seen = now;
    return missed;
}

uint32_t board_get_tick_count(void)
{
    return (uint32_t)read_ticks(NULL);
}

/* ticks * (reload+1) + elapsed cycles in the current period, divided by cycles per µs
 * (the core clock is a whole number of MHz: 168 or 16). 64-bit: wraps after 3e5 years. */
uint64_t board_get_time_us(void)
{
    board_stm32f4_state_t *b = &board_state;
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
    return (uint8_t *)(uintptr_t)(slot == BOARD_GAIN_SLOT_A ? FLASH_SECTOR1_ADDR : FLASH_SECTOR2_ADDR);
}

static bool gain_range_ok(board_gain_slot_t slot, uint32_t offset, uint32_t len)
{
    return (unsigned)slot < BOARD_GAIN_SLOT_COUNT && offset <= GAIN_SLOT_BYTES &&
           len <= GAIN_SLOT_BYTES - offset;
}

uint32_t board_get_gain_slot_bytes(void)
{
    return GAIN_SLOT_BYTES;
}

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
    while ((FLASH_SR & FLASH_SR_BSY) != 0u) {
    }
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
 * flash fetches while the sector erases (about 0.25 s typical for 16 KiB); the PWM keeps
 * running from its registers meanwhile. */
static int flash_erase_sector16(uint32_t sector, const uint8_t *base)
{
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
    for (uint32_t i = 0; rc == 0 && i < FLASH_SECTOR_16K_BYTES; i++) {
        if (base[i] != 0xFFu) {
            rc = -BOARD_ERR_FLASH;
        }
    }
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
    return flash_erase_sector16(slot == BOARD_GAIN_SLOT_A ? 1u : 2u, gain_slot_base(b, slot));
}

/* Program len bytes at dst, which must all be erased (0xFF): flash when the board has it, else
 * the RAM copy (emulation). Byte programming (PSIZE x8) works at any supply voltage and any
 * alignment; with `words` and dst, len multiples of 4, word programming (PSIZE x32: a quarter
 * of the flash stall, needs VDD 2.7..3.6 V, which the clock setup's 5 wait states at 168 MHz
 * assume already). Read back and compared after programming. */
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
    }
    FLASH_CR = FLASH_CR_LOCK;
    flash_flush_caches();
    if (rc == 0 && memcmp(dst, buf, len) != 0) {
        rc = -BOARD_ERR_FLASH;
    }
    return rc;
}

int board_write_gain_slot(board_gain_slot_t slot, uint32_t offset, const uint8_t *buf, uint32_t len)
{
    board_stm32f4_state_t *b = &board_state;
    if (!gain_range_ok(slot, offset, len) || (buf == NULL && len != 0u)) {
        return -BOARD_ERR_ARG;
    }
    return program_erased(b, gain_slot_base(b, slot) + offset, buf, len, false);
}

/* ---------------------------------------------------------------- replay region */

static uint8_t *replay_base(board_stm32f4_state_t *b)
{
    return b->info.gain_flash ? (uint8_t *)(uintptr_t)FLASH_SECTOR3_ADDR : b->replay_ram;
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
    return flash_erase_sector16(REPLAY_SECTOR, replay_base(b));
}

/* Word programming for the 16-byte floor records: 4 words of ~16 us each (100 us max, RM0090)
 * stall the flash while armed, against 16 bytes x 16 us with byte programming. */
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
    if ((unsigned)cfg->input_mode >= BOARD_INPUT_COUNT || cfg->tick_hz < 100u ||
        cfg->tick_hz > 10000u || cfg->link_baud == 0u || cfg->pulse_min_ns > cfg->pulse_neutral_ns ||
        cfg->pulse_neutral_ns > cfg->pulse_max_ns || cfg->pulse_min_ns == 0u ||
        (cfg->hse_hz != 0u && (cfg->hse_hz % 1000000u != 0u || cfg->hse_hz < 2000000u ||
                               cfg->hse_hz > 26000000u))) {
        return -BOARD_ERR_ARG;
    }
    return 0;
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
        clock_setup(b);
    }
    if (!frame_fits(b, cfg->pwm_frame_hz) || b->info.core_clock_hz / cfg->tick_hz - 1u > 0xFFFFFFu) {
        return -BOARD_ERR_ARG;
    }
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOAEN | RCC_AHB1ENR_GPIOBEN;
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN | RCC_APB1ENR_TIM3EN | RCC_APB1ENR_TIM4EN;
    RCC_APB2ENR |= RCC_APB2ENR_USART1EN;
    __asm__ volatile("dsb" ::: "memory"); /* clock enable takes effect before register access */

    b->pulse_ns = cfg->pulse_neutral_ns;
    b->neutral_compare = pulse_ns_to_ticks(b, cfg->pulse_neutral_ns);
    pwm_setup(b);
    gpio_set_af(GPIOA_BASE, 5u, 1u, false); /* TIM2_CH1 servo */

    encoder_setup(TIM3_BASE);
    encoder_setup(TIM4_BASE);
    gpio_set_af(GPIOA_BASE, 6u, 2u, true);
    gpio_set_af(GPIOA_BASE, 7u, 2u, true);
    gpio_set_af(GPIOB_BASE, 6u, 2u, true);
    gpio_set_af(GPIOB_BASE, 7u, 2u, true);

    link_setup(b);
    gpio_set_af(GPIOA_BASE, 9u, 7u, false);
    gpio_set_af(GPIOA_BASE, 10u, 7u, true);

    b->link_rx_dropped = 0u;
    b->ready = true;
    tick_setup(b);
    return 0;
}

void board_get_info(board_info_t *info)
{
    *info = board_state.info;
}

static void servo_neutral_now(const board_stm32f4_state_t *b)
{
    TIM_CCR1(TIM2_BASE) = b->neutral_compare;
}

bool board_stm32f4_detect_emulator(void)
{
    return detect_emulator();
}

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
