/* gainfile.c: parse the runner's binary gain-set form into gains_set_t (host only: uses stdio). */
#include "gainfile.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

typedef struct {
    const uint8_t *p;
    size_t left;
    int bad;
} rd_t;

static const uint8_t *take(rd_t *r, size_t n)
{
    if (r->bad || r->left < n) {
        r->bad = 1;
        return NULL;
    }
    const uint8_t *p = r->p;
    r->p += n;
    r->left -= n;
    return p;
}

static uint32_t le32(const uint8_t *b) { return b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24; }

static void get_f32(rd_t *r, float *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        const uint8_t *b = take(r, 4);
        if (!b) return;
        uint32_t u = le32(b);
        memcpy(&v[i], &u, 4);
    }
}

static void get_i32(rd_t *r, int32_t *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        const uint8_t *b = take(r, 4);
        if (!b) return;
        v[i] = (int32_t)le32(b);
    }
}

int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen)
{
    static uint8_t buf[8 + 64 + 4 + GAINS_MAX_ENTRIES * GAINS_ENTRY_WIRE_BYTES + 1];
    FILE *f = fopen(path, "rb");
    if (!f) {
        snprintf(err, errlen, "gain file %s: %s", path, strerror(errno));
        return -1;
    }
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    rd_t r = {buf, n, 0};
    const uint8_t *magic = take(&r, 8);
    if (!magic || memcmp(magic, "AEROGNS1", 8) != 0) {
        snprintf(err, errlen, "gain file %s: not a runner gain file (bad magic)", path);
        return -1;
    }
    memset(out, 0, sizeof *out);
    const uint8_t *name = take(&r, GAINS_NAME_LEN);
    const uint8_t *hash = take(&r, GAINS_HASH_LEN);
    const uint8_t *cnt = take(&r, 4);
    if (r.bad) {
        snprintf(err, errlen, "gain file %s: truncated header", path);
        return -1;
    }
    memcpy(out->name, name, GAINS_NAME_LEN);
    memcpy(out->hash, hash, GAINS_HASH_LEN);
    uint16_t ne = (uint16_t)(cnt[0] | cnt[1] << 8);
    if (ne < 1 || ne > GAINS_MAX_ENTRIES) {
        snprintf(err, errlen, "gain file %s: %u entries (want 1..%d)", path, ne, GAINS_MAX_ENTRIES);
        return -1;
    }
    if (r.left != (size_t)ne * GAINS_ENTRY_WIRE_BYTES) {
        snprintf(err, errlen, "gain file %s: %zu bytes of entries, want %zu", path, r.left,
                 (size_t)ne * GAINS_ENTRY_WIRE_BYTES);
        return -1;
    }
    out->n_entries = ne;
    for (unsigned i = 0; i < ne; i++) {
        gains_entry_t *e = &out->entry[i];
        const uint8_t *ns = take(&r, 2);
        e->n_states = (uint16_t)(ns[0] | ns[1] << 8);
        get_f32(&r, &e->airspeed_lo_m_s, 1);
        get_f32(&r, &e->airspeed_hi_m_s, 1);
        get_f32(&r, &e->design_airspeed_m_s, 1);
        get_f32(&r, &e->tick_hz, 1);
        get_f32(&r, e->Phi, GAINS_MAX_STATES * GAINS_MAX_STATES);
        get_f32(&r, e->Gamma, GAINS_MAX_STATES);
        get_f32(&r, e->L, GAINS_MAX_STATES * GAINS_N_OUT);
        get_f32(&r, e->C, GAINS_N_OUT * GAINS_MAX_STATES);
        get_f32(&r, e->K, GAINS_MAX_STATES);
        const uint8_t *q = take(&r, 8);
        e->q.phi = (int8_t)q[0];
        e->q.gamma = (int8_t)q[1];
        e->q.l = (int8_t)q[2];
        e->q.c = (int8_t)q[3];
        e->q.k = (int8_t)q[4];
        e->q.x = (int8_t)q[5];
        e->q.y = (int8_t)q[6];
        e->q.u = (int8_t)q[7];
        static gains_entry_t want;
        want = *e;
        get_i32(&r, want.Phi_q, GAINS_MAX_STATES * GAINS_MAX_STATES);
        get_i32(&r, want.Gamma_q, GAINS_MAX_STATES);
        get_i32(&r, want.L_q, GAINS_MAX_STATES * GAINS_N_OUT);
        get_i32(&r, want.C_q, GAINS_N_OUT * GAINS_MAX_STATES);
        get_i32(&r, want.K_q, GAINS_MAX_STATES);
        if (r.bad) {
            snprintf(err, errlen, "gain file %s: entry %u truncated", path, i);
            return -1;
        }
        int rc = gains_entry_finalize(e);
        if (rc != 0) {
            snprintf(err, errlen, "gain file %s: entry %u: %s", path, i, gains_err_names[-rc]);
            return -1;
        }
        if (memcmp(e->Phi_q, want.Phi_q, sizeof e->Phi_q) || memcmp(e->Gamma_q, want.Gamma_q, sizeof e->Gamma_q) ||
            memcmp(e->L_q, want.L_q, sizeof e->L_q) || memcmp(e->C_q, want.C_q, sizeof e->C_q) ||
            memcmp(e->K_q, want.K_q, sizeof e->K_q)) {
            snprintf(err, errlen,
                     "gain file %s: entry %u: the firmware's quantised matrices differ from the design tool's",
                     path, i);
            return -1;
        }
    }
    return 0;
}
