/* Gain store: the in-memory gain-set struct, staged upload, validation, atomic swap, A/B persistence. */
#ifndef AEROCTL_GAINS_H
#define AEROCTL_GAINS_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "core_names.h"

/*
 * A gain set is a schedule of entries, each one discrete observer + feedback design valid on an
 * airspeed interval [airspeed_lo_m_s, airspeed_hi_m_s). Conventions (python-control):
 *   u  = -K x^                              (dlqr)
 *   x^+ = Phi x^ + Gamma u + L (y - C x^)   (dlqe one-step predictor, L = A P C' (C P C' + R)^-1)
 * with y = [h_m, alpha_rad], u = flap command beta_com_rad as actually applied after servo shaping.
 *
 * Matrix storage (only the leading n_states rows/columns are used, the rest must be 0):
 *   PhiT[GAINS_MAX_STATES * GAINS_MAX_STATES] n x n, column-major: Phi_ij = PhiT[j*16 + i]
 *   Gamma[GAINS_MAX_STATES]                   n x 1
 *   LT[GAINS_N_OUT * GAINS_MAX_STATES]        n x 2, column-major: L_im = LT[m*16 + i]
 *   C[GAINS_N_OUT * GAINS_MAX_STATES]         2 x n, row-major: C[m*16 + j]
 *   K[GAINS_MAX_STATES]                       1 x n
 * Phi and L are held by columns (the float observer sums every row at once, column by column:
 * obs_float.c), everywhere else they are row-major: the quantised copies Phi_q[i*16 + j] and
 * L_q[i*2 + m] (the fixed build sums row by row), the canonical bytes (digest), the wire
 * message and the gain-set file. gains_entry_set_rows() / gains_entry_get_rows() convert.
 *
 * Fixed-point copies (used by the fixed build only, checked by validation in both builds):
 * X_q[i] = round(X[i] * 2^q.X) saturated to int32, e.g. Phi_q[i] = round(Phi[i] * 2^q.phi).
 * q.x, q.y, q.u are the formats of the state estimate, the measurement and the flap command.
 * Every entry of a set must have the same n_states and q.x, so x^ carries over a switch.
 *
 * Initialising from generated C (the design tool's codegen renders build/gen/gains_default.h):
 *
 *   static const gains_set_t gains_default = {
 *       .name = "nata-1997-u19",
 *       .hash = { 0x12, 0x34, ... 32 bytes ... },
 *       .n_entries = 1,
 *       .entry = {
 *           [0] = {
 *               .n_states = 12, .airspeed_lo_m_s = 15.0f, .airspeed_hi_m_s = 25.0f,
 *               .design_airspeed_m_s = 19.06f, .tick_hz = 1000.0f,
 *               .PhiT = { 0.999..., ... },  .Gamma = { ... }, .LT = { ... }, .C = { ... }, .K = { ... },
 *               .q = { .phi = 30, .gamma = 28, .l = 24, .c = 30, .k = 24, .x = 24, .y = 26, .u = 26 },
 *               .Phi_q = { ... }, .Gamma_q = { ... }, .L_q = { ... }, .C_q = { ... }, .K_q = { ... },
 *               .digest = { ... 32 bytes, see gains_entry_serialize ... },
 *           },
 *       },
 *   };
 *
 * Unlisted array elements are zero, as the padding rows/columns must be. Floats printed "%.9g".
 *
 * Digests. entry.digest = SHA-256(gains_entry_serialize(entry)); the canonical bytes are, all
 * little-endian, in this order: n_states u16, airspeed_lo_m_s f32, airspeed_hi_m_s f32,
 * design_airspeed_m_s f32, tick_hz f32, Phi[256] f32 (row-major), Gamma[16] f32, L[32] f32 (row-major), C[32] f32,
 * K[16] f32, q.{phi,gamma,l,c,k,x,y,u} 8 x i8, Phi_q[256] i32, Gamma_q[16] i32, L_q[32] i32,
 * C_q[32] i32, K_q[16] i32  (GAINS_ENTRY_WIRE_BYTES bytes in all). This guards the in-memory
 * and stored copy (including the quantised matrices); it is not the protocol's wire digest.
 * The link layer checks the wire digest (proto_gain_entry_check_digest), copies the message
 * into a gains_entry_t and calls gains_entry_finalize(), which quantises and digests.
 * set.hash is the SHA-256 of the gain-set file (opaque here): every entry of a staged set must
 * carry the same one, and it is reported in telemetry and acks.
 */

#define GAINS_MAX_STATES       16
#define GAINS_N_OUT            2
#define GAINS_MAX_ENTRIES      8
#define GAINS_NAME_LEN         32
#define GAINS_HASH_LEN         32
#define GAINS_ENTRY_WIRE_BYTES (2 + 4 * 4 + 2 * 4 * (256 + 16 + 32 + 32 + 16) + 8)

typedef struct {
    int8_t phi, gamma, l, c, k; /* fractional bits of the matrices */
    int8_t x, y, u;             /* fractional bits of x^, y, u */
} gains_qfmt_t;

typedef struct {
    uint16_t n_states;     /* 1..GAINS_MAX_STATES */
    float airspeed_lo_m_s; /* valid for lo <= airspeed < hi */
    float airspeed_hi_m_s;
    float design_airspeed_m_s;
    float tick_hz;                                   /* discretisation rate; must equal the board tick */
    float PhiT[GAINS_MAX_STATES * GAINS_MAX_STATES]; /* column-major (above) */
    float Gamma[GAINS_MAX_STATES];
    float LT[GAINS_N_OUT * GAINS_MAX_STATES]; /* column-major (above) */
    float C[GAINS_N_OUT * GAINS_MAX_STATES];
    float K[GAINS_MAX_STATES];
    gains_qfmt_t q;
    int32_t Phi_q[GAINS_MAX_STATES * GAINS_MAX_STATES];
    int32_t Gamma_q[GAINS_MAX_STATES];
    int32_t L_q[GAINS_MAX_STATES * GAINS_N_OUT];
    int32_t C_q[GAINS_N_OUT * GAINS_MAX_STATES];
    int32_t K_q[GAINS_MAX_STATES];
    uint8_t digest[GAINS_HASH_LEN]; /* SHA-256 of the canonical bytes */
    /* Derived from the quantised copies by gains_entry_bound (not digested, not stored, not on
     * the wire): which int64 sums of products cannot overflow, so the fixed build may skip the
     * per-term saturation there (bit-identical: a saturating add that cannot fire is a plain
     * add). A row is marked when sum_j |X_q[j]| <= 2^32 - 1: with |x| <= 2^31 for any int32
     * operand, every partial sum stays within 2^63 - 2^31. 0 (zero-initialised) = saturate all. */
    uint32_t q_nosat_rows;
    /* Also by gains_entry_bound: 1 + j when row m of C has its only nonzero element at column j,
     * in the floats and in C_q alike (the rig's designs: C picks h and alpha), so that C x^ is one
     * product per row (obs_float.c, obs_fixed.c); 0 (zero-initialised) = use the whole row. */
    uint8_t c_col1[GAINS_N_OUT];
} gains_entry_t;

/* Bits of gains_entry_t.q_nosat_rows: predictor row i (row i of Phi, Gamma_i and row i of L, one
 * sum: bounded together), row m of C, K. */
#define GAINS_NOSAT_X(i) (1u << (i))
#define GAINS_NOSAT_C(m) (1u << (GAINS_MAX_STATES + (m)))
#define GAINS_NOSAT_K    (1u << (GAINS_MAX_STATES + GAINS_N_OUT))

typedef struct {
    char name[GAINS_NAME_LEN];              /* NUL padded; not necessarily NUL terminated when full */
    uint8_t hash[GAINS_HASH_LEN];           /* see above; reported in telemetry and acks */
    uint16_t n_entries;                     /* 0 = no set loaded */
    gains_entry_t entry[GAINS_MAX_ENTRIES]; /* ordered by airspeed, non-overlapping */
} gains_set_t;

/* Raw storage for A/B persistence: two slots of slot_size bytes each. Functions return 0 or < 0. */
typedef struct {
    void *ctx;
    uint32_t slot_size;
    int (*read)(void *ctx, unsigned slot, uint32_t offset, void *buf, uint32_t len);
    int (*erase)(void *ctx, unsigned slot);
    int (*write)(void *ctx, unsigned slot, uint32_t offset, const void *buf, uint32_t len);
} gains_storage_t;

typedef enum {
    GAINS_OK = 0,
    GAINS_ERR_SIZE = -1,        /* n_states/n_entries/index out of range */
    GAINS_ERR_NONFINITE = -2,   /* NaN or Inf in a float field */
    GAINS_ERR_PADDING = -3,     /* non-zero outside the n_states block */
    GAINS_ERR_QFMT = -4,        /* a format outside 0..31 or quantised copy != float */
    GAINS_ERR_DIGEST = -5,      /* entry digest mismatch */
    GAINS_ERR_SET_HASH = -6,    /* entries staged under different set hashes */
    GAINS_ERR_AIRSPEED = -7,    /* lo >= hi, or ranges overlapping/unordered */
    GAINS_ERR_MISMATCH = -8,    /* entries disagree on n_states, q.x or tick_hz */
    GAINS_ERR_UNSTABLE = -9,    /* Phi - L C or Phi - Gamma K not Schur stable */
    GAINS_ERR_INCOMPLETE = -10, /* commit before every entry was staged */
    GAINS_ERR_ARMED = -11,      /* swap requested while armed */
    GAINS_ERR_STORAGE = -12,    /* storage callback failed or too small */
    GAINS_ERR_NO_VALID_SLOT = -13,
    GAINS_ERR_EMPTY = -14, /* save/commit of an empty set */
    GAINS_ERR_TICK = -15,  /* tick_hz differs from the board tick */
    GAINS_ERR_COUNT = 16   /* number of codes (error k is -k) */
} gains_err_t;

extern const char gains_err_names[GAINS_ERR_COUNT][CORE_NAME_LEN];

typedef struct {
    float tick_hz; /* board tick; entries must match it (0 = do not check) */
} gains_params_t;

/* Staging, validation scratch and the double buffer: the active set is set[active]. */
typedef struct {
    gains_set_t set[2];
    uint8_t active;                                         /* index of the active set */
    uint16_t staged_count;                                  /* entries staged so far (must arrive in order 0, 1, ...) */
    uint16_t staged_total;                                  /* n_entries announced by the first upload */
    uint32_t save_seq;                                      /* sequence number of the newest record in storage */
    double scratch[2][GAINS_MAX_STATES * GAINS_MAX_STATES]; /* stability check (double: gains.c) */
} gains_state_t;

/* Phi and L from / to their row-major form (Phi[i*16 + j], L[i*2 + m], as on the wire and in the
 * canonical bytes), all GAINS_MAX_STATES rows, padding included. */
void gains_entry_set_rows(gains_entry_t *e, const float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES],
                          const float L[GAINS_MAX_STATES * GAINS_N_OUT]);
void gains_entry_get_rows(const gains_entry_t *e, float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES],
                          float L[GAINS_MAX_STATES * GAINS_N_OUT]);

/* Canonical byte form of an entry (digest input); buf must hold GAINS_ENTRY_WIRE_BYTES. */
size_t gains_entry_serialize(const gains_entry_t *e, uint8_t *buf);
/* SHA-256 of the canonical bytes (the entry digest; streamed, no big buffer). */
void gains_entry_digest(const gains_entry_t *e, uint8_t out[GAINS_HASH_LEN]);
/* Fill the *_q copies from the floats and formats, then the digest and q_nosat_rows. Returns 0 or < 0. */
int gains_entry_finalize(gains_entry_t *e);
/* Recompute e->q_nosat_rows from the quantised copies and e->c_col1 from C and C_q
 * (gains_install, gains_stage_entry and gains_entry_finalize call it, so every entry the store
 * holds carries a true bound). */
void gains_entry_bound(gains_entry_t *e);

int gains_entry_validate(const gains_entry_t *e, const gains_params_t *p);
/* Checks every entry and the schedule order; `scratch` may be NULL (skips the
 * stability check) or point at 2*16*16 doubles. The stability check (gains.c, "Robust Schur
 * test") forms Phi - L C and Phi - Gamma K in double from exact products, for the float and
 * the Q-format matrices, refuses rows whose terms exceed 2^20 (so forming errs < 4e-10) and
 * needs ||M^(2^j)||_inf < 0.5 for some j <= 16: a cancelling L C product
 * no longer passes. */
int gains_set_validate(const gains_set_t *s, const gains_params_t *p,
                       double (*scratch)[GAINS_MAX_STATES * GAINS_MAX_STATES]);

/* Index of the entry covering airspeed_m_s, or -1. Inline: the tick's schedule lookup. */
static inline int gains_set_find(const gains_set_t *s, float airspeed_m_s)
{
    if (!isfinite(airspeed_m_s)) return -1;
    for (uint16_t i = 0; i < s->n_entries && i < GAINS_MAX_ENTRIES; i++)
        if (airspeed_m_s >= s->entry[i].airspeed_lo_m_s && airspeed_m_s < s->entry[i].airspeed_hi_m_s) return (int)i;
    return -1;
}

/* The active set starts empty; call gains_load() and/or gains_install() afterwards. */
void gains_init(gains_state_t *st);
/* Inline: app_step asks for it several times a tick. */
static inline const gains_set_t *gains_active(const gains_state_t *st) { return &st->set[st->active]; }
/* Validate a complete set (e.g. the built-in default) and make it active. */
int gains_install(gains_state_t *st, const gains_params_t *p, const gains_set_t *s);
/* Stage entry `index` of a set of n_entries called name/set_hash. index 0 restarts staging;
 * entries must come in order. The entry is validated on arrival. */
int gains_stage_entry(gains_state_t *st, const gains_params_t *p, uint16_t index, uint16_t n_entries,
                      const char name[GAINS_NAME_LEN], const uint8_t set_hash[GAINS_HASH_LEN], const gains_entry_t *e);
/* Validate the staged set and swap it in (only when !armed; call at a tick boundary). */
int gains_commit(gains_state_t *st, const gains_params_t *p, int armed);

/* A/B persistence. Record = header{magic, version, seq, body length} | body | CRC-32 over header
 * and body. The body is compact so a whole schedule fits a 16 KiB flash sector: the set's
 * name, hash and n_entries (the bytes of gains_set_t before .entry), then for each entry the
 * bytes of gains_entry_t before .Phi_q (sizes, airspeeds, tick, the float matrices and the Q
 * formats). The quantised copies and the digest are not stored: gains_load recomputes them
 * with gains_entry_finalize (the one quantisation rule, round(float32 * 2^f)), then validates
 * the set. Save writes the slot not holding the newest valid record: erase, header, body, then
 * the CRC last, so an interrupted save leaves the previous record intact. Load picks the newest
 * valid slot. Host-endian struct bytes: a record is read back by the same build that wrote it.
 * Version 3: Phi and L by columns (version 2 records, by rows, are not read). */
#define GAINS_RECORD_MAGIC        0x41475331u /* "AGS1" */
#define GAINS_RECORD_VERSION      3u
#define GAINS_RECORD_HEADER_BYTES 16u
#define GAINS_RECORD_SET_BYTES    ((uint32_t)offsetof(gains_set_t, entry))
#define GAINS_RECORD_ENTRY_BYTES  ((uint32_t)offsetof(gains_entry_t, Phi_q))
/* The largest record (GAINS_MAX_ENTRIES entries): what a storage slot must hold. */
#define GAINS_RECORD_BYTES                                                                                             \
    (GAINS_RECORD_HEADER_BYTES + GAINS_RECORD_SET_BYTES + GAINS_MAX_ENTRIES * GAINS_RECORD_ENTRY_BYTES + 4u)
int gains_save(gains_state_t *st, const gains_storage_t *io);
int gains_load(gains_state_t *st, const gains_params_t *p, const gains_storage_t *io);

uint32_t gains_crc32(uint32_t crc, const void *data, size_t len);

#endif
