/* Innovation monitor: flags a sensor whose counts stop while the observer innovation says the wing moves. */
#ifndef AEROCTL_INNOV_H
#define AEROCTL_INNOV_H

#include <stdbool.h>
#include <stdint.h>

#include "enc.h"
#include "gains.h"

/*
 * The rule (all per tick, only while ARMED; the app re-inits the monitor otherwise):
 *   m_i   <- m_i + filter_gain * (|e_i| - m_i)      e_i = innovation of channel i in counts
 *   run   <- run + 1 if m_i >= thresh_counts[i] on some channel, else 0; also 0 while every
 *            idle_i >= persist_ticks (a held wing: see below)
 *   idle_i<- idle_i + 1 if counts_i did not change since the previous tick, else 0
 *   moving_i <- counts_i went thresh_counts[i] or more away from a reference count within the
 *            last move_ticks (the reference moves on each time it does); run <- 0 while
 *            no channel did so within persist_ticks (at rest, held, or settling in a hand)
 *   inconsistent = run >= persist_ticks && idle_i >= persist_ticks on one channel, while the
 *                  other is moving (still moving at the end of the window: a hand that stops
 *                  the wing stops the pitch a little before the plunge's last counts, and
 *                  that is not a dead encoder; a wing oscillating in plunge with its pitch
 *                  counter dead keeps moving)
 *
 * Why both halves. The innovation alone cannot tell a frozen pitch counter from honest model
 * mismatch: with alpha frozen at 19 m/s the observer follows the frozen alpha (|e_alpha| < 2
 * counts) and the plunge innovation oscillates at about +-23 counts, while the single-entry
 * u19p06 design flown at 25 m/s (6 m/s off its design point, the edge of its interval) shows
 * +-33 counts with every sensor healthy. Neither can a stopped counter alone: a wing at rest
 * stops both counters. A moving wing changes its counts every few ticks; a dead cable or a
 * stuck decoder does not. So the trip needs a sustained large innovation (the model says the
 * wing moves) and a counter that has not changed for the same time, while the other counter
 * did change: both counters still is a wing at rest or held by hand (the hand is a force the
 * model lacks, |e_h| ~70 counts, both counts frozen), so it never trips; nor does a hand that
 * pushes the wing (both counters move, however large the innovation). A counter dead before
 * arming trips as soon as the other moves (a hand, a release, a gust) with the innovation the
 * dead one causes. (Until issue 16 a count that had not changed once since arming never
 * tripped, because the host build's kinematic hand clamped the pitch exactly while moving the
 * plunge; the hand of experiment C in the host build is a force, so the pitch moves with it,
 * as it does under a real hand.) Not detected: both encoders dropping out at once. The app
 * also re-seeds the observer while the wing is held (app.c observer_update), so the
 * innovation of a hold stays small.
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
    uint32_t move_ticks;              /* "moving": thresh_counts covered within this many ticks, >= 1 */
} innov_params_t;

typedef struct {
    float mean_abs_counts[GAINS_N_OUT]; /* filtered |e| */
    uint32_t run_ticks;                 /* consecutive ticks with some filtered |e| over threshold */
    uint32_t idle_ticks[GAINS_N_OUT];   /* consecutive ticks with an unchanged count */
    int32_t last_counts[GAINS_N_OUT];
    int32_t move_ref[GAINS_N_OUT];      /* reference count of the moving test */
    uint32_t move_age[GAINS_N_OUT];     /* ticks since the count last went thresh away from it */
    bool primed;                        /* last_counts valid */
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
