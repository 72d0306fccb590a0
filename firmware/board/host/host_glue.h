/* host_glue.h: what the host programs (sim runner, pty firmware) share around the core: gain and replay storage, board config, the hand pre-roll. */
#ifndef AEROCTL_HOST_GLUE_H
#define AEROCTL_HOST_GLUE_H

#include "app.h"
#include "board_host.h"
#include "plant.h"

/* One-line user errors of the host programs: "<prog>: error: ...", exit status 2. */
void host_set_prog(const char *name);
_Noreturn void host_die(const char *fmt, ...);
/* A finite number from an option's text, or host_die naming the flag. */
double host_num(const char *flag, const char *text);
/* Up to n colon-separated finite numbers ("1.5:2:-3") into v; returns how many (host_die on
 * more than n or a non-number). */
int host_fields(const char *flag, const char *text, double *v, int n);
/* Two finite numbers "A,B" into *a, *b, or host_die("<flag>: want <what>, got '<text>'"). */
void host_pair(const char *flag, const char *text, const char *what, double *a, double *b);

/* The storage tables of the core: firmware/board/board_storage.h; the servo side of the
 * board configuration from the rig: firmware/board/board_rig.h (every board). */


/* A hand push (experiment C): --push h=M,alpha=RAD|alpha_deg=DEG,at=S,for=S[,ramp=S]: from time
 * `at` the hand pulls the wing to (h, alpha) over `ramp` (default 0.3 s), holds it for `for`
 * seconds, lets go (plant_add_hand). Unknown keys, a missing at/for, non-finite values,
 * |h| > 0.04 m or |alpha| > 0.4 rad are host_die'd naming the flag. */
typedef struct {
    double h_m, alpha_rad, at_s, for_s, ramp_s;
} host_push_t;
void host_push_parse(const char *flag, const char *text, host_push_t *push);

#endif
