/* startup.c: vector table, reset handler (FPU on, .data/.bss set up) and fault entry for the STM32F405. */
#include <stdint.h>

#include "board_stm32f4.h"
#include "stm32f405_regs.h"

extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
int main(void);

void Reset_Handler(void);
void HardFault_Handler(void);
void NMI_Handler(void);
void SysTick_Handler(void);
void USART1_IRQHandler(void);
void USART2_IRQHandler(void);
void USART3_IRQHandler(void);

/* Any exception or IRQ without its own handler is a bug: treat it like a HardFault (servo to
 * neutral, report, stop) rather than spin silently. */
#define UNEXPECTED HardFault_Handler

/* 16 system exceptions + 82 STM32F405 IRQs. Entry 0 is the initial stack pointer. Every
 * entry starts as UNEXPECTED and the few used ones are overridden (hence the pragma). */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Woverride-init"
__attribute__((section(".isr_vector"), used)) static const uintptr_t vector_table[16u + IRQ_COUNT_F405] = {
    [2 ... 16u + IRQ_COUNT_F405 - 1u] = (uintptr_t)UNEXPECTED,
    [0] = (uintptr_t)&_estack,
    [1] = (uintptr_t)Reset_Handler,
    [2] = (uintptr_t)NMI_Handler,
    [3] = (uintptr_t)HardFault_Handler,
    [15] = (uintptr_t)SysTick_Handler,
    [16u + IRQ_USART1] = (uintptr_t)USART1_IRQHandler,
    [16u + IRQ_USART2] = (uintptr_t)USART2_IRQHandler,
    [16u + IRQ_USART3] = (uintptr_t)USART3_IRQHandler,
};
#pragma GCC diagnostic pop

void Reset_Handler(void)
{
    /* FPU first: the compiler may use s-registers anywhere after this point. */
    SCB_CPACR |= SCB_CPACR_CP10_CP11_FULL;
    __asm__ volatile("dsb\n\tisb" ::: "memory");

    uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    SCB_VTOR = (uint32_t)(uintptr_t)vector_table;
    SCB_CCR |= SCB_CCR_DIV_0_TRP; /* integer divide by zero faults instead of yielding 0 */
    (void)main();
    board_exit(BOARD_EXIT_FAIL); /* main never returns; if it does that is a failure */
}

/* Pick the stack the fault frame was pushed on (EXC_RETURN bit 2) and hand it to C. */
__attribute__((naked)) void HardFault_Handler(void)
{
    __asm__ volatile("tst lr, #4\n\t"
                     "ite eq\n\t"
                     "mrseq r0, msp\n\t"
                     "mrsne r0, psp\n\t"
                     "b board_stm32f4_fault\n\t");
}

/* newlib's init-array walker calls these when linked with -nostartfiles. */
void _init(void) {}
void _fini(void) {}
