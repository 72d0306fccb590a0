/* Observer, float build: single-precision predictor step (Cortex-M4F class). */
#include "obs.h"

#include <math.h>

#define NS GAINS_MAX_STATES
#define NO GAINS_N_OUT

const char *obs_numeric_build(void) { return "float"; }

/* x * 0 is +-0 for every finite x and NaN for an infinity or a NaN (IEEE 754; never folded
 * without -ffinite-math-only), so one fused sum fmaf(x, 0, z) per value (z stays +-0 while all
 * are finite, NaN after any that is not) and one comparison tell whether all are finite. */
static inline __attribute__((always_inline)) bool obs_valid_n(const obs_state_t *s, const gains_entry_t *e, uint16_t n)
{
    (void)e;
    float z = fmaf(s->innov[0], 0.0f, 0.0f);
    z = fmaf(s->innov[1], 0.0f, z);
    _Pragma("GCC unroll 16") for (uint16_t i = 0; i < n; i++) z = fmaf(s->xhat[i], 0.0f, z);
    return z == 0.0f;
}

void obs_xhat(const obs_state_t *s, const gains_entry_t *e, float x[GAINS_MAX_STATES])
{
    const uint16_t n = e->n_states < NS ? e->n_states : NS;
    for (uint16_t i = 0; i < n; i++) x[i] = s->xhat[i];
}

/*
 * The step for n states. Every multiply-accumulate is an explicit fused one, fmaf(a, b, acc):
 * one rounding per term, the same on every build (a Cortex-M4F VFMA, an x86-64 FMA instruction
 * where the host build enables it, else libm's correctly rounded fmaf), while -ffp-contract=off
 * keeps the compiler from fusing anything else. Called with a compile-time n (the 12-state fast
 * path below) the compiler unrolls every loop and keeps x^ in registers: on the Cortex-M4F that
 * is 2 instructions per multiply-accumulate (load, VFMA) instead of ~6 with the run-time trip
 * counts. The arithmetic is the same expression in the same order for every n, so the fast path
 * is bit-identical to the general one. Against a separate multiply and add the result differs
 * by float rounding only (one rounding per term fewer); test_core_equivalence.py bounds the
 * float build against a float64 reference.
 */
/* GCC and Clang both read this pragma; it unrolls the compile-time (fast-path) loops whole
 * even at -O2, which the firmware builds use. */
#define OBS_UNROLL _Pragma("GCC unroll 16")

static inline __attribute__((always_inline)) void obs_step_n(obs_state_t *s, const gains_entry_t *e, const float y[NO],
                                                             float u_rad, uint16_t n)
{
    /* x^ in a local copy: the compiler cannot know s->xhat is not one of e's floats, so it
     * would reload it for every row; and x^ can then be updated in place. */
    float x[NS];
    OBS_UNROLL
    for (uint16_t j = 0; j < NS; j++) x[j] = s->xhat[j];
    float innov[NO];
    /* A C row with one nonzero element c at column j (gains_entry_t.c_col1, the rig's designs):
     * while every x^_j is finite (the sum z of x^_j * 0 is then 0, else NaN) each zero term adds
     * +-0 to the sum, which changes neither a nonzero sum nor the +0 it starts from, so the whole
     * row is fmaf(c, x^_j, +0); a non-finite x^ takes the whole rows, as before. */
    const unsigned j0 = e->c_col1[0], j1 = e->c_col1[1];
    int c_done = 0;
    if (j0 && j1 && j0 <= n && j1 <= n) {
        float z = 0.0f;
        OBS_UNROLL
        for (uint16_t j = 0; j < n; j++) z = fmaf(x[j], 0.0f, z);
        if (z == 0.0f) {
            innov[0] = y[0] - fmaf(e->C[j0 - 1u], s->xhat[j0 - 1u], 0.0f);
            innov[1] = y[1] - fmaf(e->C[NS + j1 - 1u], s->xhat[j1 - 1u], 0.0f);
            c_done = 1;
        }
    }
    for (int m = 0; m < NO && !c_done; m++) {
        float cx = 0.0f;
        OBS_UNROLL
        for (uint16_t j = 0; j < n; j++) cx = fmaf(e->C[m * NS + j], x[j], cx);
        innov[m] = y[m] - cx;
    }
    /* x^ is written in place: the rows read the copy x */
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) {
        float acc = 0.0f;
        OBS_UNROLL
        for (uint16_t j = 0; j < n; j++) acc = fmaf(e->Phi[i * NS + j], x[j], acc);
        acc = fmaf(e->Gamma[i], u_rad, acc);
        for (int m = 0; m < NO; m++) acc = fmaf(e->L[i * NO + m], innov[m], acc);
        s->xhat[i] = acc;
    }
    for (int m = 0; m < NO; m++) s->innov[m] = innov[m];
}

#include "obs_dispatch.h"
