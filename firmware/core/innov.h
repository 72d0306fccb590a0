/* Innovation monitor: flags a sensor whose counts stop while the observer innovation says the wing moves. */
#ifndef AEROCTL_INNOV_H
#define AEROCTL_INNOV_H

#include <stdbool.h>
#include <stdint.h>

#include "gains.h"

/*
 * The rule (all per tick, only while ARMED; the app re-inits the monitor otherwise):
 *   m_i   <- m_i + filter_gain * (|e_i| - m_i)      e_i = innovation of channel i in counts
 *   run   <- run + 1 if m_i >= thresh_counts[i] on some channel, else 0; also 0 while every
 *            idle_i >= persist_ticks (a held wing: see below)
 *   idle_i<- idle_i + 1 if counts_i did not change since the previous tick, else 0
 *   inconsistent = run >= persist_ticks && idle_i >= persist_ticks on one channel that did
 *                  change at least once since arming, while the other's idle < persist_ticks
 *
 * Why both halves. The innovation alone cannot tell a frozen pitch counter from honest model
 * mismatch: with alpha frozen at 19 m/s the observer follows the frozen alpha (|e_alpha| < 2
 * counts) and the plunge innovation oscillates at about +-23 counts, while the single-entry
 * u19p06 design flown at 25 m/s (6 m/s off its design point, the edge of its interval) shows
 * +-33 counts with every sensor healthy. Neither can a stopped counter alone: a wing at rest
 * stops both counters. A moving wing changes its counts every few ticks; a dead cable or a
 * stuck decoder does not. So the trip needs a sustained large innovation (the model says the
 * wing moves) and a counter that has not changed for the same time, while the other counter
 * did change: both counters still is a wing at rest or held by hand (operators arm before they
 * let go of the wing: the hand is a force the model lacks, |e_h| ~70 counts, both counts
 * frozen), so it never trips. Nor does a count that has not changed once since arming: the
 * hand that moves the wing to its release point while armed clamps the pitch exactly (host
 * build: plunge moves, pitch count constant for seconds, large innovation), which no check can
 * tell from a dead pitch encoder. Not detected therefore: both encoders dropping out at once,
 * and an encoder dead before arming (enc_healthy sees only glitches).
 *
 * A counter frozen while the wing is truly at rest gives a small innovation and is not
 * detected: no sensor check can see it, and it is harmless, since the reading is right until
 * the wing moves, and once it moves the innovation grows and the rule fires.
 *
 * The low-pass (time constant ~64 ms) averages |e| over the 5-6 Hz wing modes, whose
 * innovation crosses zero twice a cycle; the persistence covers the release transient (the
 * observer ran against the hand-held wing before the release: |e_h| ~70 counts for ~40 ticks)
 * and the few ticks of innovation jump at a schedule switch (x^ is kept across entries).
 */
typedef struct {
    float thresh_counts[GAINS_N_OUT]; /* per channel, on the filtered |innovation| [counts] */
    float filter_gain;                /* 0 < g <= 1: 1 / (time constant in ticks) */
    uint32_t persist_ticks;           /* N, >= 1 */
} innov_params_t;

typedef struct {
    float mean_abs_counts[GAINS_N_OUT]; /* filtered |e| */
    uint32_t run_ticks;                 /* consecutive ticks with some filtered |e| over threshold */
    uint32_t idle_ticks[GAINS_N_OUT];   /* consecutive ticks with an unchanged count */
    int32_t last_counts[GAINS_N_OUT];
    bool primed;                        /* last_counts valid */
    bool moved[GAINS_N_OUT];            /* the count changed at least once since innov_init */
} innov_state_t;

typedef struct {
    float innov_counts[GAINS_N_OUT];    /* observer innovation y - C x^, in counts */
    int32_t counts[GAINS_N_OUT];        /* encoder counts this tick (plunge, pitch) */
} innov_in_t;

typedef struct {
    bool inconsistent;                  /* the condition (see above) holds this tick */
    float ratio[GAINS_N_OUT];           /* filtered |e| / threshold */
} innov_out_t;

void innov_init(innov_state_t *s);
/* Returns 0, or -1 for unusable params (out->inconsistent false, state unchanged). A
 * non-finite innovation counts as over the threshold (until innov_init). */
int innov_step(innov_state_t *s, const innov_params_t *p, const innov_in_t *in, innov_out_t *out);

#endif
