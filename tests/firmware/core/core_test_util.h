/* Test helpers for the core: small stable gain sets and a RAM storage that can lose power. */
#ifndef CORE_TEST_UTIL_H
#define CORE_TEST_UTIL_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "gains.h"

/* A 2-state entry: a damped oscillator observed in both outputs; Phi - L C and Phi - Gamma K
 * are stable (checked by the tests through gains_entry_validate / gains_set_validate). */
static inline void tu_entry(gains_entry_t *e, float lo, float hi, float k_scale)
{
    memset(e, 0, sizeof *e);
    e->n_states = 2;
    e->airspeed_lo_m_s = lo;
    e->airspeed_hi_m_s = hi;
    e->design_airspeed_m_s = 0.5f * (lo + hi);
    e->tick_hz = 1000.0f;
    /* Phi_ij = PhiT[j * 16 + i], L_im = LT[m * 16 + i] (gains.h: by columns) */
    e->PhiT[0 * 16 + 0] = 0.99f;
    e->PhiT[1 * 16 + 0] = 0.01f;
    e->PhiT[0 * 16 + 1] = -0.02f;
    e->PhiT[1 * 16 + 1] = 0.98f;
    e->Gamma[0] = 0.001f;
    e->Gamma[1] = 0.05f;
    e->C[0 * 16 + 0] = 1.0f;
    e->C[1 * 16 + 1] = 1.0f;
    e->LT[0 * 16 + 0] = 0.3f;
    e->LT[1 * 16 + 1] = 0.3f;
    e->K[0] = 0.5f * k_scale;
    e->K[1] = 0.2f * k_scale;
    e->q = (gains_qfmt_t){.phi = 30, .gamma = 30, .l = 30, .c = 30, .k = 28, .x = 24, .y = 26, .u = 26};
    gains_entry_finalize(e);
}

static inline void tu_set(gains_set_t *s, int n_entries)
{
    memset(s, 0, sizeof *s);
    strcpy(s->name, "test-set");
    for (int i = 0; i < GAINS_HASH_LEN; i++) s->hash[i] = (uint8_t)(0xA0 + i);
    s->n_entries = (uint16_t)n_entries;
    for (int i = 0; i < n_entries; i++)
        tu_entry(&s->entry[i], 10.0f + 5.0f * (float)i, 15.0f + 5.0f * (float)i, 1.0f + (float)i);
}

/* RAM flash: erase sets 0xFF; a write budget (bytes) emulates a power cut at any byte. */
typedef struct {
    uint8_t slot[2][GAINS_RECORD_BYTES + 64];
    long budget; /* < 0: unlimited */
    int fail_read;
} tu_flash_t;

static inline int tu_read(void *ctx, unsigned slot, uint32_t off, void *buf, uint32_t len)
{
    tu_flash_t *f = ctx;
    if (f->fail_read || slot > 1 || off + len > sizeof f->slot[0]) return -1;
    memcpy(buf, f->slot[slot] + off, len);
    return 0;
}

static inline int tu_erase(void *ctx, unsigned slot)
{
    tu_flash_t *f = ctx;
    if (slot > 1) return -1;
    memset(f->slot[slot], 0xFF, sizeof f->slot[slot]);
    return 0;
}

static inline int tu_write(void *ctx, unsigned slot, uint32_t off, const void *buf, uint32_t len)
{
    tu_flash_t *f = ctx;
    if (slot > 1 || off + len > sizeof f->slot[0]) return -1;
    const uint8_t *b = buf;
    for (uint32_t i = 0; i < len; i++) {
        if (f->budget == 0) return -1; /* power gone: the rest is never written */
        if (f->budget > 0) f->budget--;
        f->slot[slot][off + i] = b[i];
    }
    return 0;
}

static inline gains_storage_t tu_storage(tu_flash_t *f)
{
    memset(f->slot, 0xFF, sizeof f->slot);
    f->budget = -1;
    f->fail_read = 0;
    return (gains_storage_t){f, (uint32_t)sizeof f->slot[0], tu_read, tu_erase, tu_write};
}

#endif
