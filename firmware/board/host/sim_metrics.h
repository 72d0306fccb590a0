/* sim_metrics.h: a run's verdict and figures from its ticks, in memory (the runner's batch mode). */
#ifndef AEROCTL_SIM_METRICS_H
#define AEROCTL_SIM_METRICS_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

/*
 * The runner's --batch mode reports, per scenario, what aeroctl.analysis.classify() reports for
 * a recorded run (the same keys and the same rules: groundstation/aeroctl/analysis.py), computed
 * from the ticks kept in memory instead of a run file. One difference: dominant_freq_hz is the
 * mean-crossing rate of alpha over the last half of the run (classify takes the FFT peak), which
 * agrees for the single-mode motions the verdicts are about; it only sets the envelope window.
 */
typedef struct {
    double tick_s;
    size_t n, cap;
    double *h_m, *alpha_rad; /* every tick's (max |h|, max |alpha|: a pass over them at the end) */
    double max_flap;         /* max |flap| over the ticks so far (NaN ignored; from 0) */
    int tripped;             /* the safety machine latched a fault */
    int trip_code;
    double trip_time_s;
    uint32_t events;                /* the OR of every tick's event bits */
    uint32_t stall_mask, stop_mask; /* which event bits are a stall, a stop */
} sim_metrics_t;

/* Start a run of ticks `tick_s` apart; n_hint ticks are expected (0 = unknown). A tick's event
 * bits (sim_metrics_add) with a bit of stall_mask are a stall, with a bit of stop_mask a stop.
 * 0 or -1 (memory). */
int sim_metrics_init(sim_metrics_t *m, double tick_s, size_t n_hint, uint32_t stall_mask, uint32_t stop_mask);
/* Room for twice as many ticks (sim_metrics_add when full). 0 or -1 (memory). */
int sim_metrics_grow(sim_metrics_t *m);
/* max(v, |a|) as fmax(v, fabs(a)) for v not NaN (a NaN a leaves v), without the libm call. The
 * largest non-NaN |x| whatever the order, so the running maxima below are the same doubles as
 * a pass over the kept ticks at the end. */
static inline double sim_max_abs_acc(double v, double a)
{
    a = fabs(a);
    return a > v ? a : v;
}

/* One recorded tick. fault: the safety state is the fault state (trip_code its reason); events:
 * the tick's event bits (the runner passes the plant's flags: stall_mask and stop_mask say which
 * are a stall and a stop). Inline: it runs every tick of a batch scenario. 0 or -1 (memory). */
static inline int sim_metrics_add(sim_metrics_t *m, double t_s, double h_m, double alpha_rad, double flap_rad,
                                  int fault, int trip_code, uint32_t events)
{
    if (m->n == m->cap && sim_metrics_grow(m) != 0) return -1;
    m->h_m[m->n] = h_m;
    m->alpha_rad[m->n] = alpha_rad;
    m->n++;
    m->max_flap = sim_max_abs_acc(m->max_flap, flap_rad);
    if (fault && !m->tripped) {
        m->tripped = 1;
        m->trip_code = trip_code;
        m->trip_time_s = t_s;
    }
    m->events |= events;
    return 0;
}
/* Print the figures as one JSON object's members (no braces), trip names indexed by code. */
void sim_metrics_print_json(FILE *f, const sim_metrics_t *m, const char *const *trip_names, int n_trip_names);
void sim_metrics_free(sim_metrics_t *m);

#endif
