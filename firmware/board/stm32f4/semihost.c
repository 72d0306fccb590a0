/* semihost.c: SYS_EXIT_EXTENDED through BKPT 0xAB (ARM semihosting spec v2, operation 0x20). */
#include "semihost.h"

#include <stdint.h>

#define SEMIHOST_SYS_EXIT_EXTENDED            0x20u
#define SEMIHOST_ADP_STOPPED_APPLICATION_EXIT 0x20026u

_Noreturn void semihost_exit(int code)
{
    /* Parameter block: reason, then the exit code the host reports. */
    volatile uint32_t block[2] = {SEMIHOST_ADP_STOPPED_APPLICATION_EXIT, (uint32_t)code};
    register uint32_t r0 __asm__("r0") = SEMIHOST_SYS_EXIT_EXTENDED;
    register volatile uint32_t *r1 __asm__("r1") = block;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    for (;;) {
        __asm__ volatile("wfi");
    }
}
