/* semihost.h: the one ARM semihosting call the board needs (SYS_EXIT_EXTENDED), for emulated runs only. */
#ifndef AEROCTL_SEMIHOST_H
#define AEROCTL_SEMIHOST_H

/* Ends the emulator with `code` as its exit status. Only call it when an emulator (or a
 * debugger) handles BKPT 0xAB: on a bare board the breakpoint itself faults. */
_Noreturn void semihost_exit(int code);

#endif /* AEROCTL_SEMIHOST_H */
