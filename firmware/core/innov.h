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
 *   swinging_i <- counts_i reversed within the last reverse_ticks: it went thresh_counts[i] or
 *            more back from its furthest count in the direction it was going, within
 *            persist_ticks of reaching that count, in an episode of such reversals (none
 *            reverse_ticks apart) that began swing_min_ticks ago or more
 *   inconsistent = run >= persist_ticks && idle_i >= persist_ticks on one channel, while the
 *                  other is moving (still moving at the end of the window: a hand that stops
 *                  the wing stops the pitch a little before the plunge's last counts, and
 *                  that is not a dead encoder; a wing oscillating in plunge with its pitch
 *                  counter dead keeps moving) and swinging (below)
 *
 * Why the swing. A hand that pushes the armed wing is a force the model lacks, and it stops
 * one axis as well as it moves the other: the host build's hand (a spring 20 times the rig's,
 * critically damped) pulling the wing in plunge holds the pitch to the count while the
 * plunge slides, and pulling it in pitch holds the plunge; the observer, which knows no hand,
 * then shows the innovation of a dead encoder (|e_h| 15-180 counts for 0.1 s with the pitch
 * count still and the plunge moving 5-900 counts, or the pitch creeping 5-9 counts under a
 * still plunge count: 8 of 150 random armed pushes at 16 and 25 m/s tripped, in the lockstep
 * runner as on the host build). Over 0.1 s a
 * hand moves an axis one way (to where it is taking the wing, or creeping there; at 25 m/s
 * the airload can ease the pitch back by a few counts over 50 ms and more under the hand); a
 * free wing, the only motion the model explains, swings back and forth at its modes, turning
 * back within 0.1 s of each extreme, and that is what a wing with a dead counter does: every
 * dead counter of a free wing in the same campaign (released, kicked, diverging) had the other
 * count swing so within 0.2 s before the rule fired, and the swing changed none of their trip
 * ticks. The episode must be swing_min_ticks (50 ms) old: a wing let go by
 * a hand that was still moving it swings back at once, with the other count still for the
 * ticks it takes to start (one armed push in 750 released the plunge that way 11 ms before
 * the pitch count first moved). A counter that dies under the hand trips once the hand lets
 * go (0.17-0.35 s after the release, measured) instead of while it pushes: one axis held still
 * by a hand and one held still by a dead counter give the same counts and innovation; what
 * tells them apart is that the free wing swings.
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
 * pushes the wing so that both counters move, however large the innovation; a hand that
 * holds one axis to the count while it moves the other is told by the swing (above). A
 * counter dead before arming trips as soon as the other swings (a release, a kick, a gust)
 * with the innovation the dead one causes. Not detected: both encoders dropping out at once;
 * and a dead plunge counter whose frozen reading the observer follows: at 16 m/s with the
 * plunge counter dead from rest, a 20 N plunge kick swings the wing +-2 mm while both
 * innovations stay within +-4 counts (the observer explains the pitch it sees without the
 * plunge it does not). The app re-seeds the observer while the wing is held disarmed (app.c
 * observer_update), so the innovation at an arm on release starts small.
 *
 * A counter frozen while the wing is truly at rest gives a small innovation and is not
 * detected: no sensor check can see it, and it is harmless, since the reading is right until
 * the wing moves, and once it moves the innovation grows and the rule fires (but for the
 * dead plunge counter above).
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
    uint32_t reverse_ticks;           /* "swinging": a reversal within this many ticks, >= 1 */
    uint32_t swing_min_ticks;         /* ... in an episode of swinging this old at least */
} innov_params_t;

typedef struct {
    float mean_abs_counts[GAINS_N_OUT]; /* filtered |e| */
    uint32_t run_ticks;                 /* consecutive ticks with some filtered |e| over threshold */
    uint32_t idle_ticks[GAINS_N_OUT];   /* consecutive ticks with an unchanged count */
    int32_t last_counts[GAINS_N_OUT];
    int32_t move_ref[GAINS_N_OUT];        /* reference count of the moving test */
    uint32_t move_age[GAINS_N_OUT];       /* ticks since the count last went thresh away from it */
    int32_t swing_ext[GAINS_N_OUT];       /* furthest count in the current direction */
    int8_t swing_dir[GAINS_N_OUT];        /* +1 up, -1 down, 0 none yet */
    uint32_t swing_age[GAINS_N_OUT];      /* ticks since the count last reversed */
    uint32_t swing_turn_age[GAINS_N_OUT]; /* ticks since it reached swing_ext */
    uint32_t swing_since[GAINS_N_OUT];    /* ticks since the episode's first reversal */
    bool primed;                          /* last_counts valid */
} innov_state_t;

typedef struct {
    float innov_counts[GAINS_N_OUT]; /* observer innovation y - C x^, in counts */
    int32_t counts[GAINS_N_OUT];     /* encoder counts this tick (plunge, pitch) */
} innov_in_t;

typedef struct {
    bool inconsistent;        /* the condition (see above) holds this tick */
    float ratio[GAINS_N_OUT]; /* filtered |e| / threshold */
} innov_out_t;

void innov_init(innov_state_t *s);
/* Whether p is usable: 0 < filter_gain <= 1, thresholds > 0, persist/move/reverse ticks >= 1.
 * Checked where the params are made (app_params_from_rig refuses a rig that gives others). */
bool innov_params_valid(const innov_params_t *p);
/* Returns 0, or -1 for unusable params (out->inconsistent false, state unchanged). A
 * non-finite innovation counts as over the threshold (until innov_init). */
int innov_step(innov_state_t *s, const innov_params_t *p, const innov_in_t *in, innov_out_t *out);
/* innov_step without the params check, for params innov_params_valid() accepted once where they
 * were made (the app's, app_params_from_rig): the same result for those. For any other params it
 * reads and writes only *s and *out as well (nothing is indexed or divided by a param as an
 * integer), so a hostile value can make the monitor wrong but not unsafe. */
void innov_update(innov_state_t *s, const innov_params_t *p, const innov_in_t *in, innov_out_t *out);

#endif
