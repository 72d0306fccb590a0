/* board_stm32f4.h: STM32F4-only extras beyond board.h (fault entry, register read-back for the board self-test). */
#ifndef AEROCTL_BOARD_STM32F4_H
#define AEROCTL_BOARD_STM32F4_H

#include <stdint.h>

#include "../board.h"

/* Timer register values behind the servo output, so a test can check the µs→compare
 * conversion on a machine that models no PWM pin. */
typedef struct {
    uint32_t compare_ticks; /* TIM2 CCR1: pulse width in timer ticks */
    uint32_t period_ticks;  /* TIM2 ARR + 1: frame length in timer ticks */
    uint32_t timer_clock_hz;
} board_stm32f4_pwm_t;
void board_stm32f4_read_pwm(board_stm32f4_pwm_t *pwm);

/* True when running under an emulator (QEMU's RCC reads 0); usable before board_init, so main
 * can pick BOARD_INPUT_HIL there (no quadrature decoder or PWM pin is emulated). */
bool board_stm32f4_detect_emulator(void);

/* Sleep until the link rx ring holds a byte (returns at once when it already does; may also
 * return on any other interrupt, e.g. SysTick). For the HIL loop, which is paced by frames. */
void board_stm32f4_wait_link_rx(void);

/* Called by HardFault_Handler with the stacked exception frame (r0-r3, r12, lr, pc, xpsr). */
_Noreturn void board_stm32f4_fault(const uint32_t *frame);

#endif /* AEROCTL_BOARD_STM32F4_H */
