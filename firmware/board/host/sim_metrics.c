/* sim_metrics.c: aeroctl.analysis.classify() over ticks kept in memory (the runner's batch mode). */
#include "sim_metrics.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#define SIM_PI        3.14159265358979323846
#define H_RES_M       1e-5 /* classify()'s defaults: one count of each encoder */
#define ALPHA_RES_RAD (2.0 * SIM_PI / 10000.0)
#define MAX_WINDOWS   4096

int sim_metrics_init(sim_metrics_t *m, double tick_s, size_t n_hint, uint32_t stall_mask, uint32_t stop_mask)
{
    memset(m, 0, sizeof *m);
    m->tick_s = tick_s;
    m->stall_mask = stall_mask;
    m->stop_mask = stop_mask;
    m->cap = n_hint ? n_hint : 1024;
    m->h_m = malloc(m->cap * sizeof *m->h_m);
    m->alpha_rad = malloc(m->cap * sizeof *m->alpha_rad);
    if (!m->h_m || !m->alpha_rad) {
        sim_metrics_free(m);
        return -1;
    }
    return 0;
}

void sim_metrics_free(sim_metrics_t *m)
{
    free(m->h_m);
    free(m->alpha_rad);
    m->h_m = m->alpha_rad = NULL;
    m->n = m->cap = 0;
}

static int grow(double **p, size_t cap)
{
    double *q = realloc(*p, cap * sizeof *q);
    if (!q) return -1;
    *p = q;
    return 0;
}

int sim_metrics_grow(sim_metrics_t *m)
{
    size_t cap = 2 * m->cap;
    if (grow(&m->h_m, cap) || grow(&m->alpha_rad, cap)) return -1;
    m->cap = cap;
    return 0;
}


/* sim_max_abs_acc() over |x[i] - mu|, i < n, from 0. The result is the largest non-NaN |x[i] - mu|
 * (or 0) whatever order the elements are taken in, so the loop keeps four running maxima in
 * two-double vectors (the same subtraction per element) and combines them at the end: the same
 * double as the one-at-a-time loop in fewer instructions. */
typedef double v2d __attribute__((vector_size(16)));
typedef long long v2l __attribute__((vector_size(16)));
static inline v2d vmax_abs_acc(v2d v, v2d a)
{
    const v2l bits = (v2l)a & (v2l){0x7fffffffffffffffLL, 0x7fffffffffffffffLL}; /* fabs */
#if defined(__SSE2__)
    /* MAXPD is its first operand where that is greater, else its second: |a| > v ? |a| : v per
     * lane, a NaN |a| included (as sim_max_abs_acc, which GCC compiles to MAXSD) */
    return (v2d)_mm_max_pd((__m128d)bits, (__m128d)v);
#else
    const v2l gt = (v2l)((v2d)bits > v); /* all ones where |a| > v: false for a NaN, as above */
    return (v2d)((bits & gt) | ((v2l)v & ~gt));
#endif
}
static double max_abs_dev(const double *x, size_t n, double mu)
{
    v2d m0 = {0.0, 0.0}, m1 = m0;
    const v2d mv = {mu, mu};
    size_t i = 0;
    for (; i + 4 <= n; i += 4) {
        v2d a, b;
        memcpy(&a, x + i, sizeof a);
        memcpy(&b, x + i + 2, sizeof b);
        m0 = vmax_abs_acc(m0, a - mv);
        m1 = vmax_abs_acc(m1, b - mv);
    }
    double v = 0.0;
    v = sim_max_abs_acc(v, m0[0]);
    v = sim_max_abs_acc(v, m0[1]);
    v = sim_max_abs_acc(v, m1[0]);
    v = sim_max_abs_acc(v, m1[1]);
    for (; i < n; i++) v = sim_max_abs_acc(v, x[i] - mu);
    return v;
}

/* max |x| of x[0..n) and of y[0..n) (max_abs_dev(x, n, 0.0) without the subtraction, which
 * leaves x as it is, -0.0 and NaN included), both in one pass */
static void max_abs2(const double *x, const double *y, size_t n, double *mx, double *my)
{
    v2d m0 = {0.0, 0.0}, m1 = m0, m2 = m0, m3 = m0;
    size_t i = 0;
    for (; i + 4 <= n; i += 4) {
        v2d a, b, c, d;
        memcpy(&a, x + i, sizeof a);
        memcpy(&b, x + i + 2, sizeof b);
        memcpy(&c, y + i, sizeof c);
        memcpy(&d, y + i + 2, sizeof d);
        m0 = vmax_abs_acc(m0, a);
        m1 = vmax_abs_acc(m1, b);
        m2 = vmax_abs_acc(m2, c);
        m3 = vmax_abs_acc(m3, d);
    }
    double v = 0.0, w = 0.0;
    v = sim_max_abs_acc(v, m0[0]);
    v = sim_max_abs_acc(v, m0[1]);
    v = sim_max_abs_acc(v, m1[0]);
    v = sim_max_abs_acc(v, m1[1]);
    w = sim_max_abs_acc(w, m2[0]);
    w = sim_max_abs_acc(w, m2[1]);
    w = sim_max_abs_acc(w, m3[0]);
    w = sim_max_abs_acc(w, m3[1]);
    for (; i < n; i++) {
        v = sim_max_abs_acc(v, x[i]);
        w = sim_max_abs_acc(w, y[i]);
    }
    *mx = v;
    *my = w;
}

static double mean(const double *x, size_t n)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) s += x[i];
    return n ? s / (double)n : 0.0;
}

/* analysis.window_peaks: peak |x - mean| (times scale) in consecutive windows ending at the last
 * sample; returns how many were written to env. */
static size_t window_len(double dt, double window_s)
{
    long w = lrint(nearbyint(window_s / dt));
    return (size_t)(w < 2 ? 2 : w);
}

static size_t window_peaks(const double *x, size_t n, double dt, double window_s, double scale, double *env)
{
    if (n < 2) return 0;
    size_t len = window_len(dt, window_s);
    size_t k = n / len;
    if (k == 0) {
        env[0] = max_abs_dev(x, n, mean(x, n)) * scale;
        return 1;
    }
    if (k > MAX_WINDOWS) k = MAX_WINDOWS; /* the newest windows: every use looks at the end */
    const double *seg = x + (n - k * len);
    for (size_t i = 0; i < k; i++) {
        const double *s = seg + i * len;
        env[i] = max_abs_dev(s, len, mean(s, len)) * scale;
    }
    return k;
}

/* window_peaks(x + n - n_tail, n_tail, dt, window_s, 1.0, env) from the peaks `raw` (scale 1.0)
 * of a longer stretch ending at the same sample: the windows end at the last sample, so the
 * tail's windows are the last of the longer stretch's (the same samples, the same sums). */
static size_t tail_window_peaks(const double *raw, size_t n_raw, const double *x, size_t n, size_t n_tail, double dt,
                                double window_s, double *env)
{
    if (n_tail < 2) return 0;
    size_t k = n_tail / window_len(dt, window_s);
    if (k == 0) return window_peaks(x + n - n_tail, n_tail, dt, window_s, 1.0, env);
    if (k > MAX_WINDOWS) k = MAX_WINDOWS;
    memcpy(env, raw + (n_raw - k), k * sizeof *env);
    return k;
}

/* Mean-crossing rate of x over its last half [Hz]; < 0 when undefined (as classify's None).
 * In the same pass, the sums of squares over that half (i from n / 2 on, in order) of x into
 * *sx and of y into *sy (the RMS figures'). */
static double crossing_freq_sq(const double *x, const double *y, size_t n, double dt, double *sx, double *sy)
{
    const double *half = x + n / 2, *yh = y + n / 2;
    size_t m = n - n / 2;
    double s2x = 0.0, s2y = 0.0;
    if (m < 16) {
        for (size_t i = 0; i < m; i++) {
            s2y += yh[i] * yh[i];
            s2x += half[i] * half[i];
        }
        *sx = s2x;
        *sy = s2y;
        return -1.0;
    }
    double mu = mean(half, m);
    int prev = 0;
    size_t crossings = 0;
    for (size_t i = 0; i < m; i++) {
        double v = half[i] - mu;
        int s = v > 0.0 ? 1 : (v < 0.0 ? -1 : 0);
        if (s && prev && s != prev) crossings++;
        if (s) prev = s;
        s2y += yh[i] * yh[i];
        s2x += half[i] * half[i];
    }
    *sx = s2x;
    *sy = s2y;
    if (crossings == 0) return -1.0;
    return 0.5 * (double)crossings / ((double)m * dt);
}

static void json_num(FILE *f, const char *key, double v, int first)
{
    fprintf(f, "%s\"%s\": ", first ? "" : ", ", key);
    if (isfinite(v))
        fprintf(f, "%.17g", v);
    else
        fputs("null", f);
}

void sim_metrics_print_json(FILE *f, const sim_metrics_t *m, const char *const *trip_names, int n_trip_names)
{
    static double env_a[MAX_WINDOWS], env_h[MAX_WINDOWS], env_all[MAX_WINDOWS], env_allh[MAX_WINDOWS];
    const size_t n = m->n;
    const double dt = m->tick_s, deg = 180.0 / SIM_PI;
    /* max |x| of the ticks: the largest non-NaN |x|, or 0 */
    double mh, ma;
    max_abs2(m->h_m, m->alpha_rad, n, &mh, &ma);
    const int stall = (m->events & m->stall_mask) != 0, stop = (m->events & m->stop_mask) != 0;

    /* settling: first time after which |h| < 5 % max|h| and |alpha| < 5 % max|alpha| for good */
    double settling = NAN;
    {
        size_t last = n, i = n;
        /* four ticks at a time from the end while none is at or above a threshold (|x| >= inf
         * holds for no x when that axis's max is 0, as the scalar test's max > 0), then the
         * scalar test from the block that has one */
        const double th = mh > 0 ? 0.05 * mh : INFINITY, ta = ma > 0 ? 0.05 * ma : INFINITY;
        const v2d thv = {th, th}, tav = {ta, ta};
        const v2l absm = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL};
        for (; i >= 4; i -= 4) {
            v2d h0, h1, a0, a1;
            memcpy(&h0, m->h_m + i - 4, sizeof h0);
            memcpy(&h1, m->h_m + i - 2, sizeof h1);
            memcpy(&a0, m->alpha_rad + i - 4, sizeof a0);
            memcpy(&a1, m->alpha_rad + i - 2, sizeof a1);
#if defined(__SSE2__)
            /* the same comparisons, OR-ed and tested in SSE2 intrinsics (the vector extension's
             * OR of comparisons compiles to scalar code) */
            const __m128d am = (__m128d)absm, tv = (__m128d)thv, av = (__m128d)tav;
            const __m128d hh =
                _mm_or_pd(_mm_cmpge_pd(_mm_and_pd((__m128d)h0, am), tv), _mm_cmpge_pd(_mm_and_pd((__m128d)h1, am), tv));
            const __m128d ha =
                _mm_or_pd(_mm_cmpge_pd(_mm_and_pd((__m128d)a0, am), av), _mm_cmpge_pd(_mm_and_pd((__m128d)a1, am), av));
            if (_mm_movemask_pd(_mm_or_pd(hh, ha))) break;
#else
            const v2l hit = ((v2l)((v2d)((v2l)h0 & absm) >= thv) | (v2l)((v2d)((v2l)h1 & absm) >= thv)) |
                ((v2l)((v2d)((v2l)a0 & absm) >= tav) | (v2l)((v2d)((v2l)a1 & absm) >= tav));
            if (hit[0] | hit[1]) break;
#endif
        }
        while (i-- > 0) {
            if ((mh > 0 && fabs(m->h_m[i]) >= 0.05 * mh) || (ma > 0 && fabs(m->alpha_rad[i]) >= 0.05 * ma)) {
                last = i;
                break;
            }
        }
        if (last == n)
            settling = n ? 0.0 : NAN;
        else if (last + 1 < n)
            settling = (double)(last + 1) * dt;
    }
    const double t_end = n ? (double)(n - 1) * dt : 0.0;
    double sa, sh; /* the RMS figures' sums of squares over the last half */
    double fdom = crossing_freq_sq(m->alpha_rad, m->h_m, n, dt, &sa, &sh);
    const double f_env = fdom > 0 ? fdom : 2.0;
    const double win = fmax(0.25, 1.0 / fmax(f_env, 0.1));
    size_t quarter = n - n / 4, half = n / 2;
    /* the last half's windows (then in counts), and the last quarter's as the tail of them */
    size_t nall = window_peaks(m->alpha_rad + half, n - half, dt, win, 1.0, env_all);
    size_t nallh = window_peaks(m->h_m + half, n - half, dt, win, 1.0, env_allh);
    size_t na = tail_window_peaks(env_all, nall, m->alpha_rad, n, n - quarter, dt, win, env_a);
    size_t nh = tail_window_peaks(env_allh, nallh, m->h_m, n, n - quarter, dt, win, env_h);
    for (size_t i = 0; i < nall; i++) env_all[i] *= 1.0 / ALPHA_RES_RAD;
    for (size_t i = 0; i < nallh; i++) env_allh[i] *= 1.0 / H_RES_M;

    int growing = 0;
    {
        const double *envs[2] = {env_all, env_allh};
        const size_t ns[2] = {nall, nallh};
        const double peaks[2] = {ma / ALPHA_RES_RAD, mh / H_RES_M};
        for (int i = 0; i < 2; i++) {
            const double *e = envs[i];
            size_t k = ns[i];
            if (k >= 3 && e[k - 1] > 1.1 * e[k - 3] && e[k - 1] > fmax(3.0, 0.25 * peaks[i])) growing = 1;
        }
    }
    int steady = 0;
    {
        const double *envs[2] = {env_a, env_h};
        const size_t ns[2] = {na, nh};
        const double res[2] = {ALPHA_RES_RAD, H_RES_M};
        for (int i = 0; i < 2; i++) {
            size_t k = ns[i];
            if (k < 2) continue;
            double mu = mean(envs[i], k);
            if (!(mu > 2 * res[i])) continue;
            int all = 1;
            for (size_t j = 0; j < k; j++) all &= fabs(envs[i][j] - mu) <= 0.1 * mu;
            if (all) steady = 1;
        }
    }
    int settled = isfinite(settling) && settling < t_end;
    const char *verdict = m->tripped ? "tripped"
        : (stop || stall || growing) ? "diverged"
        : settled                    ? "decayed"
        : steady                     ? "lco"
                                     : "decaying";

    fprintf(f, "\"verdict\": \"%s\"", verdict);
    json_num(f, "duration_s", t_end, 0);
    json_num(f, "ticks", (double)n, 0);
    json_num(f, "settling_time_s", settling, 0);
    json_num(f, "max_abs_h_m", mh, 0);
    json_num(f, "max_abs_alpha_deg", ma * deg, 0);
    json_num(f, "max_abs_flap_deg", m->max_flap * deg, 0);
    json_num(f, "dominant_freq_hz", fdom > 0 ? fdom : NAN, 0);
    json_num(f, "final_amplitude_h_m", nh ? env_h[nh - 1] : 0.0, 0);
    json_num(f, "final_amplitude_alpha_deg", na ? env_a[na - 1] * deg : 0.0, 0);
    { /* RMS over the last half: the size of what is left (sub-count hunting included) */
        size_t k = n - half;
        json_num(f, "rms_h_m_last_half", k ? sqrt(sh / (double)k) : 0.0, 0);
        json_num(f, "rms_alpha_deg_last_half", k ? sqrt(sa / (double)k) * deg : 0.0, 0);
    }
    if (m->tripped) {
        const char *name = m->trip_code >= 0 && m->trip_code < n_trip_names ? trip_names[m->trip_code] : "?";
        fprintf(f, ", \"tripped\": {\"reason_code\": %d, \"reason\": \"%s\", \"time_s\": %.17g}", m->trip_code, name,
                m->trip_time_s);
    } else {
        fputs(", \"tripped\": null", f);
    }
    fprintf(f, ", \"stall_reached\": %s, \"stop_reached\": %s", stall ? "true" : "false", stop ? "true" : "false");
}
