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
 * keeps the compiler from fusing anything else. Against a separate multiply and add the result
 * differs by float rounding only (one rounding per term fewer); test_core_equivalence.py bounds
 * the float build against a float64 reference.
 *
 * Row i of x^+ is one sum, in this order: Phi_i0 x^_0, ..., Phi_i,n-1 x^_n-1, Gamma_i u,
 * L_i0 e_0, L_i1 e_1. It is formed for all rows at once, column by column (acc_i += Phi_ij x^_j
 * for every i, then the next j): each row's terms are the same operations in the same order as a
 * row-by-row sum, so the result is bit for bit the same, while the rows are independent
 * operations on consecutive floats of a column (gains_entry_t holds Phi and L by columns): an
 * x86-64 host does 8 rows in one vector FMA, the Cortex-M4F keeps the 12 sums in registers (a
 * load and a VFMA per term). Called with a compile-time n (the 12-state fast path,
 * obs_dispatch.h) the loops over rows unroll whole; the arithmetic is the same for every n, so
 * the fast path is bit-identical to the general one.
 */
/* GCC and Clang both read this pragma; it unrolls the compile-time (fast-path) loops whole
 * even at -O2, which the firmware builds use. */
#define OBS_UNROLL _Pragma("GCC unroll 16")
/* the loop over columns: unrolled by 6 (two passes for 12 states), so that the x86-64 build
 * vectorises each column's rows; unrolled whole, it builds every column's x^_j vectors up front
 * and spills them */
#define OBS_UNROLL_COLS _Pragma("GCC unroll 6")

/* The innovation y - C x^. A C row with one nonzero element c at column j (gains_entry_t.c_col1,
 * the rig's designs): while every x^_j is finite each zero term adds +-0 to the sum, which
 * changes neither a nonzero sum nor the +0 it starts from, so the whole row is
 * fmaf(c, x^_j, +0) (one_col). And every x^_j is finite when row 0 of x^+ is: a non-finite x^_j
 * makes Phi_0j x^_j an infinity or a NaN (0 * inf is NaN), and no later term makes a non-finite
 * sum finite again. So the step forms x^+ with the one-column innovation and checks row 0 at the
 * end (a lane the x86-64 build has in hand, not a second scalar sum of row 0 beside the vectors):
 * finite, that innovation was the whole rows' and x^+ is stored; otherwise (a non-finite x^, or a
 * sum that overflowed) it returns false with *s untouched, and the caller steps again with the
 * whole rows, as for any other C. Either way x^+ and the innovation are those of the whole rows. */
static inline __attribute__((always_inline)) bool obs_kernel(obs_state_t *s, const gains_entry_t *e, const float y[NO],
                                                             float u_rad, uint16_t n, bool one_col)
{
    const float *const x = s->xhat; /* only read: x^ is written after its last read */
    float innov[NO];
    if (one_col) {
        const unsigned j0 = e->c_col1[0], j1 = e->c_col1[1];
        innov[0] = y[0] - fmaf(e->C[j0 - 1u], x[j0 - 1u], 0.0f);
        innov[1] = y[1] - fmaf(e->C[NS + j1 - 1u], x[j1 - 1u], 0.0f);
    } else {
        for (int m = 0; m < NO; m++) {
            float cx = 0.0f;
            OBS_UNROLL
            for (uint16_t j = 0; j < n; j++) cx = fmaf(e->C[m * NS + j], x[j], cx);
            innov[m] = y[m] - cx;
        }
    }
    float acc[NS];
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) acc[i] = 0.0f;
    OBS_UNROLL_COLS
    for (uint16_t j = 0; j < n; j++) {
        const float xj = x[j];
        OBS_UNROLL
        for (uint16_t i = 0; i < n; i++) acc[i] = fmaf(e->PhiT[j * NS + i], xj, acc[i]);
    }
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) acc[i] = fmaf(e->Gamma[i], u_rad, acc[i]);
    for (int m = 0; m < NO; m++) {
        const float em = innov[m];
        OBS_UNROLL
        for (uint16_t i = 0; i < n; i++) acc[i] = fmaf(e->LT[m * NS + i], em, acc[i]);
    }
    if (one_col && !(fmaf(acc[0], 0.0f, 0.0f) == 0.0f)) return false;
    OBS_UNROLL
    for (uint16_t i = 0; i < n; i++) s->xhat[i] = acc[i];
    for (int m = 0; m < NO; m++) s->innov[m] = innov[m];
    return true;
}

/* The whole rows of C: any C, and the step again after a one-column step that found x^+ not
 * finite (rare: a function of its own, off the fast path's frame). */
static __attribute__((noinline)) void obs_step_rows(obs_state_t *s, const gains_entry_t *e, const float y[NO],
                                                    float u_rad, uint16_t n)
{
    (void)obs_kernel(s, e, y, u_rad, n, false);
}

static inline __attribute__((always_inline)) void obs_step_n(obs_state_t *s, const gains_entry_t *e, const float y[NO],
                                                             float u_rad, uint16_t n)
{
    const unsigned j0 = e->c_col1[0], j1 = e->c_col1[1];
    if (!(j0 && j1 && j0 <= n && j1 <= n && obs_kernel(s, e, y, u_rad, n, true))) obs_step_rows(s, e, y, u_rad, n);
}

#include "obs_dispatch.h"
