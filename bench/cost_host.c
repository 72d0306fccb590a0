/* Host micro-benchmark: cost of the observer + feedback vs state count, and of plant_step vs RK4 sub-steps. */
/*
 * Prints one JSON object on stdout. Times are CPU nanoseconds per call (CLOCK_PROCESS_CPUTIME_ID,
 * so time spent descheduled on the shared machine does not count), the median of `reps` blocks.
 * The observer matrices are synthetic (Phi = 0.5 I plus small couplings, so x^ stays bounded);
 * the cost of obs_step does not depend on the values, only on n.
 * usage: cost_host MODEL_TOML [reps]
 */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ctl.h"
#include "obs.h"
#include "plant.h"

static double cpu_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof v[0], cmp_double);
    return v[n / 2];
}

static double obs_cost_ns(int n, int reps)
{
    static gains_entry_t e; /* large: keep it off the stack */
    memset(&e, 0, sizeof e);
    e.n_states = (uint16_t)n;
    e.tick_hz = 1000.0f;
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) e.PhiT[j * GAINS_MAX_STATES + i] = (i == j) ? 0.5f : 0.01f / (float)(1 + i + j);
        e.Gamma[i] = 0.001f * (float)i;
        e.LT[0 * GAINS_MAX_STATES + i] = 0.01f;
        e.LT[1 * GAINS_MAX_STATES + i] = 0.02f;
        e.K[i] = 0.1f;
    }
    e.C[0 * GAINS_MAX_STATES + 0] = 1.0f;
    e.C[1 * GAINS_MAX_STATES + 1] = 1.0f;
    obs_state_t s;
    obs_init(&s);
    const int calls = 20000;
    double t[64];
    float y[2] = {0.001f, 0.002f}, u = 0.0f, sink = 0.0f;
    for (int r = 0; r < reps; r++) {
        double t0 = cpu_ns();
        for (int k = 0; k < calls; k++) {
            y[0] = (k & 1) ? 0.001f : -0.001f;
            obs_step(&s, &e, y, u);
            u = ctl_feedback_rad(&e, &s);
            sink += u;
        }
        t[r] = (cpu_ns() - t0) / calls;
    }
    if (sink != sink) fprintf(stderr, "nan\n");
    return median(t, reps);
}

static double plant_cost_ns(const char *model, int substeps, int nonlinear, int reps)
{
    plant_config_t c = plant_config_default();
    c.substeps = substeps;
    c.nonlinear_cam = nonlinear;
    plant_t *p = NULL;
    char err[256];
    if (plant_create(model, &c, &p, err, sizeof err) < 0) {
        fprintf(stderr, "cost_host: %s\n", err);
        exit(1);
    }
    double u = 19.06, t0s = 0.0;
    plant_set_airspeed_profile(p, &t0s, &u, 1, PLANT_PROFILE_LINEAR);
    const int calls = 5000;
    double t[64];
    for (int r = 0; r < reps; r++) {
        double x[PLANT_N_STATES] = {0.01, 0.0};
        plant_set_initial_state(p, x);
        double t0 = cpu_ns();
        for (int k = 0; k < calls; k++) {
            plant_write_servo_pulse_us(p, 1500.0 + ((k / 40) & 1 ? 20.0 : -20.0));
            plant_step(p);
        }
        t[r] = (cpu_ns() - t0) / calls;
    }
    plant_destroy(p);
    return median(t, reps);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: cost_host MODEL_TOML [reps]\n");
        return 2;
    }
    int reps = argc > 2 ? atoi(argv[2]) : 7;
    if (reps < 1 || reps > 64) reps = 7;
    printf("{\"obs_feedback_ns\": {");
    const int ns[] = {8, 12, 16};
    for (int i = 0; i < 3; i++) printf("%s\"%d\": %.2f", i ? ", " : "", ns[i], obs_cost_ns(ns[i], reps));
    printf("}, \"plant_step_ns\": {");
    const int ss[] = {1, 2, 4, 8, 16};
    for (int i = 0; i < 5; i++) printf("%s\"%d\": %.2f", i ? ", " : "", ss[i], plant_cost_ns(argv[1], ss[i], 1, reps));
    printf("}}\n");
    return 0;
}
