/* Gain store: validation, staged upload, atomic swap at a tick boundary, A/B persistence. */
#include "gains.h"

#include <assert.h>
#include <stddef.h>
#include <math.h>
#include <string.h>

#include "core_q.h"
#include "sha256.h"

const char gains_err_names[GAINS_ERR_COUNT][CORE_NAME_LEN] = {
    "ok",       "size",     "nonfinite",  "padding", "qfmt",    "digest",        "set_hash", "airspeed",
    "mismatch", "unstable", "incomplete", "armed",   "storage", "no_valid_slot", "empty",    "tick",
};
static_assert(GAINS_HASH_LEN == SHA256_DIGEST_BYTES, "digest size");
static_assert(sizeof(gains_err_names) / sizeof(gains_err_names[0]) == GAINS_ERR_COUNT,
              "gains_err_names must name every code");

#define NS GAINS_MAX_STATES
#define NO GAINS_N_OUT

/* Canonical bytes go to a buffer, a running SHA-256, or both, so digesting needs no
 * GAINS_ENTRY_WIRE_BYTES buffer on the stack: the hash takes them a whole block at a time
 * from `chunk` (one sha256_update per 64 bytes instead of one per 4-byte value). */
typedef struct {
    uint8_t *buf;
    sha256_state_t *sh;
    size_t n;
    uint8_t chunk[SHA256_BLOCK_BYTES];
    size_t chunk_len;
} sink_t;

static void put(sink_t *k, const uint8_t *b, size_t len)
{
    if (k->buf) memcpy(k->buf + k->n, b, len);
    k->n += len;
    if (!k->sh) return;
    while (len > 0) {
        size_t take = SHA256_BLOCK_BYTES - k->chunk_len;
        if (take > len) take = len;
        memcpy(k->chunk + k->chunk_len, b, take);
        k->chunk_len += take;
        b += take;
        len -= take;
        if (k->chunk_len == SHA256_BLOCK_BYTES) {
            sha256_update(k->sh, k->chunk, SHA256_BLOCK_BYTES);
            k->chunk_len = 0;
        }
    }
}

/* The bytes still in the chunk into the hash. */
static void sink_flush(sink_t *k)
{
    if (k->sh && k->chunk_len) sha256_update(k->sh, k->chunk, k->chunk_len);
    k->chunk_len = 0;
}

static void put_u32(sink_t *k, uint32_t v)
{
    const uint8_t b[4] = {(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
    put(k, b, 4);
}

static void put_f32s(sink_t *k, const float *f, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        uint32_t v;
        memcpy(&v, &f[i], sizeof v);
        put_u32(k, v);
    }
}

static void put_i32s(sink_t *k, const int32_t *v, size_t n)
{
    for (size_t i = 0; i < n; i++) put_u32(k, (uint32_t)v[i]);
}

/* The five matrices of an entry, in the order of the canonical bytes: the floats, the quantised
 * copy, the format, the used block (n_states), the storage shape (of the row-major canonical
 * form and the quantised copy) and whether the floats are held by columns (Phi, L: gains.h). */
typedef struct {
    const float *f;
    const int32_t *q;
    int8_t frac;
    uint16_t rows, cols; /* used block */
    uint16_t stride_rows, stride_cols;
    uint8_t by_cols; /* (small fields: the views live on the stack of the validation) */
} mat_view_t;
#define N_MATS 5

static void entry_mats(const gains_entry_t *e, mat_view_t m[N_MATS])
{
    const uint16_t n = e->n_states;
    m[0] = (mat_view_t){e->PhiT, e->Phi_q, e->q.phi, n, n, NS, NS, 1};
    m[1] = (mat_view_t){e->Gamma, e->Gamma_q, e->q.gamma, n, 1, NS, 1, 0};
    m[2] = (mat_view_t){e->LT, e->L_q, e->q.l, n, NO, NS, NO, 1};
    m[3] = (mat_view_t){e->C, e->C_q, e->q.c, NO, n, NO, NS, 0};
    m[4] = (mat_view_t){e->K, e->K_q, e->q.k, 1, n, 1, NS, 0};
}

static size_t mat_len(const mat_view_t *m) { return (size_t)m->stride_rows * m->stride_cols; }

/* The float at row-major index k (row k / stride_cols, column k % stride_cols). */
static float mat_f(const mat_view_t *m, size_t k)
{
    if (!m->by_cols) return m->f[k];
    const size_t r = k / m->stride_cols, c = k % m->stride_cols;
    return m->f[c * m->stride_rows + r];
}

void gains_entry_set_rows(gains_entry_t *e, const float Phi[NS * NS], const float L[NS * NO])
{
    for (size_t i = 0; i < NS; i++) {
        for (size_t j = 0; j < NS; j++) e->PhiT[j * NS + i] = Phi[i * NS + j];
        for (size_t m = 0; m < NO; m++) e->LT[m * NS + i] = L[i * NO + m];
    }
}

void gains_entry_get_rows(const gains_entry_t *e, float Phi[NS * NS], float L[NS * NO])
{
    for (size_t i = 0; i < NS; i++) {
        for (size_t j = 0; j < NS; j++) Phi[i * NS + j] = e->PhiT[j * NS + i];
        for (size_t m = 0; m < NO; m++) L[i * NO + m] = e->LT[m * NS + i];
    }
}

static void serialize(const gains_entry_t *e, sink_t *k)
{
    const uint8_t ns[2] = {(uint8_t)e->n_states, (uint8_t)(e->n_states >> 8)};
    put(k, ns, 2);
    const float hdr[4] = {e->airspeed_lo_m_s, e->airspeed_hi_m_s, e->design_airspeed_m_s, e->tick_hz};
    put_f32s(k, hdr, 4);
    mat_view_t m[N_MATS];
    entry_mats(e, m);
    for (size_t i = 0; i < N_MATS; i++)
        for (size_t j = 0; j < mat_len(&m[i]); j++) {
            const float f = mat_f(&m[i], j);
            put_f32s(k, &f, 1);
        }
    const int8_t q[8] = {e->q.phi, e->q.gamma, e->q.l, e->q.c, e->q.k, e->q.x, e->q.y, e->q.u};
    uint8_t qb[8];
    memcpy(qb, q, sizeof qb);
    put(k, qb, 8);
    for (size_t i = 0; i < N_MATS; i++) put_i32s(k, m[i].q, mat_len(&m[i]));
}

size_t gains_entry_serialize(const gains_entry_t *e, uint8_t *buf)
{
    sink_t k = {.buf = buf};
    serialize(e, &k);
    return k.n;
}

void gains_entry_digest(const gains_entry_t *e, uint8_t out[GAINS_HASH_LEN])
{
    sha256_state_t sh;
    sha256_init(&sh);
    sink_t k = {.sh = &sh};
    serialize(e, &k);
    sink_flush(&k);
    sha256_final(&sh, out);
}

/* Quantise x to Q(frac): round half away from zero of x * 2^frac, saturated to int32.
 * Scaling: the multiply by 2^frac is exact (ldexpf's bits), so the only error is the final
 * rounding (<= 0.5 LSB); |x| * 2^frac >= 2^31 saturates to INT32_MAX/INT32_MIN. */
static int32_t quantize(float x, int frac)
{
    if (!isfinite(x)) return 0;          /* never converted: float-to-int of NaN/Inf is undefined */
    float v = roundf(x * q_pow2f(frac)); /* the bits of ldexpf(x, frac) */
    if (v >= 2147483648.0f) return INT32_MAX;
    if (v <= -2147483648.0f) return INT32_MIN;
    return (int32_t)v;
}

/* The quantised copy may come from the double design value: accept one LSB plus one float ulp. */
static int q_matches(float x, int32_t xq, int frac)
{
    const float lsb = q_pow2f(-frac); /* (float)xq * lsb: the bits of ldexpf((float)xq, -frac) */
    float back = (float)xq * lsb;
    float tol = lsb + fabsf(x) * 2.4e-7f;
    if (xq == INT32_MAX || xq == INT32_MIN) return 0; /* saturated: the format is too small */
    return fabsf(back - x) <= tol;
}

static int qfmt_ok(const gains_qfmt_t *q)
{
    const int8_t f[8] = {q->phi, q->gamma, q->l, q->c, q->k, q->x, q->y, q->u};
    for (size_t i = 0; i < 8; i++)
        if (f[i] < 0 || f[i] > 31) return 0;
    return 1;
}

/* sum_j |v[j]| <= 2^32 - 1 (in uint64: at most 19 terms of 2^31, no overflow). */
static int row_bounded(const int32_t *v, size_t cols)
{
    uint64_t sum = 0;
    for (size_t j = 0; j < cols; j++) {
        int64_t x = v[j];
        sum += (uint64_t)(x < 0 ? -x : x);
    }
    return sum <= UINT32_MAX;
}

void gains_entry_bound(gains_entry_t *e)
{
    uint32_t rows = 0;
    /* every column, not only the leading n_states: padding is conservative, validation not assumed */
    /* a predictor row is one accumulator (obs_fixed.c): Phi row, Gamma_i and L row together */
    for (size_t i = 0; i < NS; i++) {
        int32_t row[NS + 1 + NO];
        memcpy(row, &e->Phi_q[i * NS], NS * sizeof row[0]);
        row[NS] = e->Gamma_q[i];
        memcpy(&row[NS + 1], &e->L_q[i * NO], NO * sizeof row[0]);
        if (row_bounded(row, NS + 1 + NO)) rows |= GAINS_NOSAT_X(i);
    }
    for (size_t m = 0; m < NO; m++)
        if (row_bounded(&e->C_q[m * NS], NS)) rows |= GAINS_NOSAT_C(m);
    if (row_bounded(e->K_q, NS)) rows |= GAINS_NOSAT_K;
    e->q_nosat_rows = rows;
    for (size_t m = 0; m < NO; m++) {
        int col = -1;
        for (size_t j = 0; j < NS; j++) {
            const int nz = e->C[m * NS + j] != 0.0f, nz_q = e->C_q[m * NS + j] != 0;
            if (nz != nz_q || (nz && col >= 0)) col = -2; /* not the same single column */
            if (nz && nz_q && col == -1) col = (int)j;
        }
        e->c_col1[m] = (uint8_t)(col >= 0 ? col + 1 : 0);
    }
}

/* Every float of the entry (header and matrices, padding included) is finite. */
static int entry_finite(const gains_entry_t *e)
{
    const float hdr[4] = {e->airspeed_lo_m_s, e->airspeed_hi_m_s, e->design_airspeed_m_s, e->tick_hz};
    for (size_t i = 0; i < 4; i++)
        if (!isfinite(hdr[i])) return 0;
    mat_view_t m[N_MATS];
    entry_mats(e, m);
    for (size_t k = 0; k < N_MATS; k++)
        for (size_t i = 0; i < mat_len(&m[k]); i++)
            if (!isfinite(m[k].f[i])) return 0;
    return 1;
}

int gains_entry_finalize(gains_entry_t *e)
{
    /* finiteness before any float-to-int conversion (a NaN reached quantize() from a signed
     * gain entry and from flash: undefined behaviour) */
    if (!entry_finite(e)) return GAINS_ERR_NONFINITE;
    if (!qfmt_ok(&e->q)) return GAINS_ERR_QFMT;
    mat_view_t m[N_MATS];
    entry_mats(e, m);
    int32_t *const q[N_MATS] = {e->Phi_q, e->Gamma_q, e->L_q, e->C_q, e->K_q}; /* m[k].q, writable */
    for (size_t k = 0; k < N_MATS; k++)
        for (size_t i = 0; i < mat_len(&m[k]); i++) q[k][i] = quantize(mat_f(&m[k], i), m[k].frac);
    gains_entry_digest(e, e->digest);
    gains_entry_bound(e);
    return GAINS_OK;
}


static int check_matrix(const mat_view_t *m)
{
    for (uint16_t r = 0; r < m->stride_rows; r++) {
        for (uint16_t c = 0; c < m->stride_cols; c++) {
            size_t i = (size_t)r * m->stride_cols + c;
            const float f = mat_f(m, i);
            if (!isfinite(f)) return GAINS_ERR_NONFINITE;
            if (r >= m->rows || c >= m->cols) {
                if (f != 0.0f || m->q[i] != 0) return GAINS_ERR_PADDING;
            } else if (!q_matches(f, m->q[i], m->frac)) {
                return GAINS_ERR_QFMT;
            }
        }
    }
    return GAINS_OK;
}

int gains_entry_validate(const gains_entry_t *e, const gains_params_t *p)
{
    uint16_t n = e->n_states;
    if (n < 1 || n > NS) return GAINS_ERR_SIZE;
    if (!isfinite(e->airspeed_lo_m_s) || !isfinite(e->airspeed_hi_m_s) || !isfinite(e->design_airspeed_m_s) ||
        !isfinite(e->tick_hz))
        return GAINS_ERR_NONFINITE;
    if (!(e->airspeed_lo_m_s < e->airspeed_hi_m_s) || e->airspeed_lo_m_s < 0.0f) return GAINS_ERR_AIRSPEED;
    if (!(e->tick_hz > 0.0f)) return GAINS_ERR_TICK;
    if (p->tick_hz > 0.0f && fabsf(e->tick_hz - p->tick_hz) > 1e-3f * p->tick_hz) return GAINS_ERR_TICK;
    if (!qfmt_ok(&e->q)) return GAINS_ERR_QFMT;
    mat_view_t mats[N_MATS];
    entry_mats(e, mats);
    for (size_t i = 0; i < N_MATS; i++) {
        int rc = check_matrix(&mats[i]);
        if (rc) return rc;
    }
    uint8_t d[GAINS_HASH_LEN];
    gains_entry_digest(e, d);
    if (memcmp(d, e->digest, GAINS_HASH_LEN) != 0) return GAINS_ERR_DIGEST;
    return GAINS_OK;
}

/* Robust Schur test. The float test it replaces formed Phi - L C in float
 * and squared in float: an entry whose L C products cancel Phi only after float rounding (true
 * spectral radius 25 in the unit test, 2047 in the review) passed as stable. Now:
 *  - M is formed in double from exact products (a product of two floats is exact in double),
 *    once from the float matrices (what the float build flies) and once from the Q-format
 *    integers (what the fixed build flies: Phi_q 2^-q.phi ..., exact in double);
 *  - a magnitude bound no rounding can hide behind: every row of |Phi| + |L||C| (or
 *    |Phi| + |Gamma||K|) must stay below GAINS_LOOP_TERM_MAX, so forming M in double errs by
 *    less than 3 * 2^-53 * 2^20 = 3.3e-10 per element; cancellation from terms of 2^30 (the
 *    attack) is refused outright;
 *  - repeated squaring in double until ||M^(2^j)||_inf < 0.5 (j <= 16): the margin to 1 is a
 *    factor 2, against relative rounding of about 1e-15 per squaring.
 * The regulator loop Phi - Gamma K is checked the same way. */
#define GAINS_LOOP_TERM_MAX 1048576.0 /* 2^20 */

static double norm_inf(const double *M, uint16_t n)
{
    double worst = 0.0;
    for (uint16_t i = 0; i < n; i++) {
        double s = 0.0;
        for (uint16_t j = 0; j < n; j++) s += fabs(M[i * NS + j]);
        if (!(s <= worst)) worst = s; /* also propagates NaN */
    }
    return worst;
}

static int schur_stable(double *restrict M, double *restrict T, uint16_t n)
{
    for (int j = 0; j <= 16; j++) {
        double a = norm_inf(M, n);
        if (!(a < 1e150)) return 0; /* NaN, Inf or diverging */
        if (a < 0.5) return 1;
        /* T = M M, each element summed over k = 0..n-1 in that order from 0.0 (row by row:
         * the inner loop runs along a row of M and of T, the same sums as a dot product per
         * element) */
        for (uint16_t r = 0; r < n; r++) {
            double *t = &T[r * NS];
            for (uint16_t c = 0; c < n; c++) t[c] = 0.0;
            for (uint16_t k = 0; k < n; k++) {
                const double m = M[r * NS + k], *mk = &M[k * NS];
                for (uint16_t c = 0; c < n; c++) t[c] += m * mk[c];
            }
        }
        memcpy(M, T, sizeof(double) * NS * NS);
    }
    return 0;
}

/* An entry's matrices as doubles: the floats, or the Q-format integers scaled exactly. */
typedef struct {
    const gains_entry_t *e;
    int quantised;
} loop_src_t;

/* 2^-frac as a double, exact (frac validated 0..31: a normal float power of two): a Q-format
 * integer times it is exact, the bits of ldexp((double)q, -frac) */
static double lsb_of(int8_t frac) { return (double)q_pow2f(-frac); }

static double mat_at(const loop_src_t *s, char which, uint16_t i, uint16_t j)
{
    const gains_entry_t *e = s->e;
    switch (which) {
    case 'P': return s->quantised ? (double)e->Phi_q[i * NS + j] * lsb_of(e->q.phi) : (double)e->PhiT[j * NS + i];
    case 'L': return s->quantised ? (double)e->L_q[i * NO + j] * lsb_of(e->q.l) : (double)e->LT[j * NS + i];
    case 'C': return s->quantised ? (double)e->C_q[i * NS + j] * lsb_of(e->q.c) : (double)e->C[i * NS + j];
    case 'G': return s->quantised ? (double)e->Gamma_q[i] * lsb_of(e->q.gamma) : (double)e->Gamma[i];
    default: return s->quantised ? (double)e->K_q[j] * lsb_of(e->q.k) : (double)e->K[j];
    }
}

/* M = Phi - L C (observer) or Phi - Gamma K (regulator); 0 when a row's terms exceed the bound. */
static int form_loop(const loop_src_t *s, int observer, double *M)
{
    uint16_t n = s->e->n_states;
    memset(M, 0, sizeof(double) * NS * NS);
    for (uint16_t i = 0; i < n; i++) {
        double row = 0.0;
        for (uint16_t j = 0; j < n; j++) {
            double phi = mat_at(s, 'P', i, j), mag = fabs(phi);
            double m = phi;
            if (observer) {
                for (uint16_t k = 0; k < NO; k++) {
                    double p = mat_at(s, 'L', i, k) * mat_at(s, 'C', k, j); /* exact for floats */
                    m -= p;
                    mag += fabs(p);
                }
            } else {
                double p = mat_at(s, 'G', i, 0) * mat_at(s, 'K', 0, j);
                m -= p;
                mag += fabs(p);
            }
            M[i * NS + j] = m;
            row += mag;
        }
        if (!(row < GAINS_LOOP_TERM_MAX)) return 0;
    }
    return 1;
}

static int loops_stable(const gains_entry_t *e, double (*scratch)[NS * NS])
{
    double *M = scratch[0], *T = scratch[1];
    for (int quantised = 0; quantised < 2; quantised++) {
        loop_src_t src = {e, quantised};
        for (int observer = 1; observer >= 0; observer--)
            if (!form_loop(&src, observer, M) || !schur_stable(M, T, e->n_states)) return 0;
    }
    return 1;
}

int gains_set_validate(const gains_set_t *s, const gains_params_t *p, double (*scratch)[NS * NS])
{
    if (s->n_entries < 1) return GAINS_ERR_EMPTY;
    if (s->n_entries > GAINS_MAX_ENTRIES) return GAINS_ERR_SIZE;
    for (uint16_t i = 0; i < s->n_entries; i++) {
        const gains_entry_t *e = &s->entry[i];
        int rc = gains_entry_validate(e, p);
        if (rc) return rc;
        if (i > 0) {
            const gains_entry_t *prev = &s->entry[i - 1];
            if (e->n_states != prev->n_states || e->q.x != prev->q.x || e->tick_hz != prev->tick_hz)
                return GAINS_ERR_MISMATCH;
            if (e->airspeed_lo_m_s < prev->airspeed_hi_m_s) return GAINS_ERR_AIRSPEED;
        }
        if (scratch && !loops_stable(e, scratch)) return GAINS_ERR_UNSTABLE;
    }
    return GAINS_OK;
}

void gains_init(gains_state_t *st) { memset(st, 0, sizeof *st); }


int gains_install(gains_state_t *st, const gains_params_t *p, const gains_set_t *s)
{
    int rc = gains_set_validate(s, p, st->scratch);
    if (rc) return rc;
    uint8_t other = (uint8_t)(1u - st->active);
    st->set[other] = *s;
    for (uint16_t i = 0; i < GAINS_MAX_ENTRIES; i++) gains_entry_bound(&st->set[other].entry[i]);
    st->active = other;
    st->staged_count = st->staged_total = 0;
    return GAINS_OK;
}

int gains_stage_entry(gains_state_t *st, const gains_params_t *p, uint16_t index, uint16_t n_entries,
                      const char name[GAINS_NAME_LEN], const uint8_t set_hash[GAINS_HASH_LEN], const gains_entry_t *e)
{
    gains_set_t *stg = &st->set[1u - st->active];
    if (n_entries < 1 || n_entries > GAINS_MAX_ENTRIES || index >= n_entries) return GAINS_ERR_SIZE;
    if (index == 0) {
        memset(stg, 0, sizeof *stg);
        memcpy(stg->name, name, GAINS_NAME_LEN);
        memcpy(stg->hash, set_hash, GAINS_HASH_LEN);
        stg->n_entries = 0;
        st->staged_total = n_entries;
        st->staged_count = 0;
    } else if (index != st->staged_count || n_entries != st->staged_total ||
               memcmp(stg->hash, set_hash, GAINS_HASH_LEN) != 0) {
        return memcmp(stg->hash, set_hash, GAINS_HASH_LEN) != 0 ? GAINS_ERR_SET_HASH : GAINS_ERR_INCOMPLETE;
    }
    int rc = gains_entry_validate(e, p);
    if (rc) return rc;
    stg->entry[index] = *e;
    gains_entry_bound(&stg->entry[index]);
    st->staged_count = (uint16_t)(index + 1);
    return GAINS_OK;
}

int gains_commit(gains_state_t *st, const gains_params_t *p, int armed)
{
    if (armed) return GAINS_ERR_ARMED;
    if (st->staged_total == 0 || st->staged_count != st->staged_total) return GAINS_ERR_INCOMPLETE;
    gains_set_t *stg = &st->set[1u - st->active];
    stg->n_entries = st->staged_total;
    int rc = gains_set_validate(stg, p, st->scratch);
    if (rc) {
        stg->n_entries = 0;
        return rc;
    }
    st->active = (uint8_t)(1u - st->active); /* the swap: one store */
    st->staged_count = st->staged_total = 0;
    return GAINS_OK;
}

/* ---- A/B persistence ---- */

uint32_t gains_crc32(uint32_t crc, const void *data, size_t len)
{
    /* CRC-32 (IEEE 802.3, reflected, poly 0xEDB88320); pass 0 to start. */
    const uint8_t *b = data;
    crc = ~crc;
    for (size_t i = 0; i < len; i++) {
        crc ^= b[i];
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static void le32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
    b[2] = (uint8_t)(v >> 16);
    b[3] = (uint8_t)(v >> 24);
}

static uint32_t get_u32(const uint8_t *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
}

/* Reads the slot header and checks length and CRC over the whole record; seq out. */
static uint32_t record_body_bytes(uint16_t n_entries)
{
    return GAINS_RECORD_SET_BYTES + (uint32_t)n_entries * GAINS_RECORD_ENTRY_BYTES;
}

static int slot_check(const gains_storage_t *io, unsigned slot, uint32_t *seq)
{
    uint8_t hdr[GAINS_RECORD_HEADER_BYTES];
    if (io->read(io->ctx, slot, 0, hdr, sizeof hdr) != 0) return GAINS_ERR_STORAGE;
    uint32_t body = get_u32(hdr + 12);
    if (get_u32(hdr) != GAINS_RECORD_MAGIC || get_u32(hdr + 4) != GAINS_RECORD_VERSION || body < record_body_bytes(1) ||
        body > record_body_bytes(GAINS_MAX_ENTRIES) ||
        (body - GAINS_RECORD_SET_BYTES) % GAINS_RECORD_ENTRY_BYTES != 0 ||
        GAINS_RECORD_HEADER_BYTES + body + 4u > io->slot_size)
        return GAINS_ERR_NO_VALID_SLOT;
    uint32_t crc = gains_crc32(0, hdr, sizeof hdr);
    uint8_t chunk[64];
    uint32_t off = GAINS_RECORD_HEADER_BYTES, end = GAINS_RECORD_HEADER_BYTES + body;
    while (off < end) {
        uint32_t n = end - off < sizeof chunk ? end - off : (uint32_t)sizeof chunk;
        if (io->read(io->ctx, slot, off, chunk, n) != 0) return GAINS_ERR_STORAGE;
        crc = gains_crc32(crc, chunk, n);
        off += n;
    }
    uint8_t tail[4];
    if (io->read(io->ctx, slot, end, tail, 4) != 0) return GAINS_ERR_STORAGE;
    if (get_u32(tail) != crc) return GAINS_ERR_NO_VALID_SLOT;
    *seq = get_u32(hdr + 8);
    return GAINS_OK;
}

/* Newest valid slot (by wrapping sequence number) or -1; seq of it out. */
static int newest_slot(const gains_storage_t *io, uint32_t *seq_out)
{
    uint32_t seq[2];
    int ok0 = slot_check(io, 0, &seq[0]) == GAINS_OK;
    int ok1 = slot_check(io, 1, &seq[1]) == GAINS_OK;
    int best = -1;
    if (ok0 && ok1)
        best = (int32_t)(seq[1] - seq[0]) > 0 ? 1 : 0;
    else if (ok0)
        best = 0;
    else if (ok1)
        best = 1;
    if (best >= 0) *seq_out = seq[best];
    return best;
}

int gains_save(gains_state_t *st, const gains_storage_t *io)
{
    const gains_set_t *s = gains_active(st);
    if (s->n_entries == 0) return GAINS_ERR_EMPTY;
    const uint32_t body = record_body_bytes(s->n_entries);
    if (io->slot_size < GAINS_RECORD_HEADER_BYTES + body + 4u) return GAINS_ERR_STORAGE;
    uint32_t seq = 0;
    int newest = newest_slot(io, &seq);
    unsigned target = newest == 0 ? 1u : 0u;
    uint32_t next = newest >= 0 ? seq + 1u : 1u;
    uint8_t hdr[GAINS_RECORD_HEADER_BYTES];
    le32(hdr, GAINS_RECORD_MAGIC);
    le32(hdr + 4, GAINS_RECORD_VERSION);
    le32(hdr + 8, next);
    le32(hdr + 12, body);
    uint32_t crc = gains_crc32(gains_crc32(0, hdr, sizeof hdr), s, GAINS_RECORD_SET_BYTES);
    for (uint16_t i = 0; i < s->n_entries; i++) crc = gains_crc32(crc, &s->entry[i], GAINS_RECORD_ENTRY_BYTES);
    uint8_t tail[4];
    le32(tail, crc);
    if (io->erase(io->ctx, target) != 0) return GAINS_ERR_STORAGE;
    if (io->write(io->ctx, target, 0, hdr, sizeof hdr) != 0) return GAINS_ERR_STORAGE;
    uint32_t off = GAINS_RECORD_HEADER_BYTES;
    if (io->write(io->ctx, target, off, s, GAINS_RECORD_SET_BYTES) != 0) return GAINS_ERR_STORAGE;
    off += GAINS_RECORD_SET_BYTES;
    for (uint16_t i = 0; i < s->n_entries; i++) {
        if (io->write(io->ctx, target, off, &s->entry[i], GAINS_RECORD_ENTRY_BYTES) != 0) return GAINS_ERR_STORAGE;
        off += GAINS_RECORD_ENTRY_BYTES;
    }
    if (io->write(io->ctx, target, off, tail, 4) != 0) return GAINS_ERR_STORAGE;
    st->save_seq = next;
    return GAINS_OK;
}

int gains_load(gains_state_t *st, const gains_params_t *p, const gains_storage_t *io)
{
    uint32_t seq[2];
    int ok[2] = {slot_check(io, 0, &seq[0]) == GAINS_OK, slot_check(io, 1, &seq[1]) == GAINS_OK};
    /* try the newest first, then the other one if the newest fails set validation */
    int order[2] = {0, 1};
    if (ok[0] && ok[1] && (int32_t)(seq[1] - seq[0]) > 0) {
        order[0] = 1;
        order[1] = 0;
    } else if (!ok[0]) {
        order[0] = 1;
        order[1] = 0;
    }
    uint8_t other = (uint8_t)(1u - st->active);
    for (int k = 0; k < 2; k++) {
        unsigned slot = (unsigned)order[k];
        if (!ok[slot]) continue;
        gains_set_t *dst = &st->set[other];
        memset(dst, 0, sizeof *dst);
        uint8_t hdr[GAINS_RECORD_HEADER_BYTES];
        if (io->read(io->ctx, slot, 0, hdr, sizeof hdr) != 0) return GAINS_ERR_STORAGE;
        uint32_t body = get_u32(hdr + 12);
        uint32_t off = GAINS_RECORD_HEADER_BYTES;
        if (io->read(io->ctx, slot, off, dst, GAINS_RECORD_SET_BYTES) != 0) return GAINS_ERR_STORAGE;
        off += GAINS_RECORD_SET_BYTES;
        int rc = dst->n_entries >= 1 && dst->n_entries <= GAINS_MAX_ENTRIES && record_body_bytes(dst->n_entries) == body
            ? GAINS_OK
            : GAINS_ERR_SIZE;
        for (uint16_t i = 0; rc == GAINS_OK && i < dst->n_entries; i++) {
            if (io->read(io->ctx, slot, off, &dst->entry[i], GAINS_RECORD_ENTRY_BYTES) != 0) return GAINS_ERR_STORAGE;
            off += GAINS_RECORD_ENTRY_BYTES;
            rc = gains_entry_finalize(&dst->entry[i]); /* quantised copies and digest */
        }
        if (rc == GAINS_OK && gains_set_validate(dst, p, st->scratch) == GAINS_OK) {
            st->active = other;
            st->save_seq = seq[slot];
            st->staged_count = st->staged_total = 0;
            return GAINS_OK;
        }
        memset(dst, 0, sizeof *dst);
    }
    return GAINS_ERR_NO_VALID_SLOT;
}
