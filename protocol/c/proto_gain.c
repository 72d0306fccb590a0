/* Gain-entry digest: serialise the numeric fields little-endian byte by byte (independent
 * of the MCU's endianness and struct padding) into SHA-256. */
#include "proto_gain.h"

#include <string.h>

#include "sha256.h"

static void put_i16(sha256_state_t *h, int16_t v)
{
    uint16_t u = (uint16_t)v;
    uint8_t b[2] = {(uint8_t)u, (uint8_t)(u >> 8)};
    sha256_update(h, b, sizeof b);
}

static void put_i8(sha256_state_t *h, int8_t v)
{
    uint8_t b = (uint8_t)v;
    sha256_update(h, &b, 1);
}

/* float32 bit pattern, little-endian; chunks of 16 values per update to keep stack small. */
static void put_f32s(sha256_state_t *h, const float *v, unsigned n)
{
    uint8_t b[64];
    while (n > 0) {
        unsigned k = n < 16u ? n : 16u;
        for (unsigned i = 0; i < k; ++i) {
            uint32_t u;
            memcpy(&u, &v[i], sizeof u);
            b[4 * i] = (uint8_t)u;
            b[4 * i + 1] = (uint8_t)(u >> 8);
            b[4 * i + 2] = (uint8_t)(u >> 16);
            b[4 * i + 3] = (uint8_t)(u >> 24);
        }
        sha256_update(h, b, 4u * k);
        v += k;
        n -= k;
    }
}

void proto_gain_entry_digest(const aeroctl_msgs_gain_entry_t *e, uint8_t out[PROTO_GAIN_DIGEST_BYTES])
{
    sha256_state_t h;
    sha256_init(&h);
    sha256_update(&h, e->set_hash, sizeof e->set_hash);
    put_i16(&h, e->entry_index);
    put_i16(&h, e->entry_count);
    put_i8(&h, e->n_states);
    const float head[4] = {e->airspeed_lo_m_s, e->airspeed_hi_m_s, e->design_airspeed_m_s, e->tick_rate_hz};
    put_f32s(&h, head, 4);
    put_i8(&h, e->phi_frac_bits);
    put_i8(&h, e->gamma_frac_bits);
    put_i8(&h, e->l_frac_bits);
    put_i8(&h, e->c_frac_bits);
    put_i8(&h, e->k_frac_bits);
    put_f32s(&h, e->Phi, 256);
    put_f32s(&h, e->Gamma, 16);
    put_f32s(&h, e->L, 32);
    put_f32s(&h, e->C, 32);
    put_f32s(&h, e->K, 16);
    sha256_final(&h, out);
}

int proto_gain_entry_check_digest(const aeroctl_msgs_gain_entry_t *e)
{
    uint8_t d[PROTO_GAIN_DIGEST_BYTES];
    proto_gain_entry_digest(e, d);
    uint8_t diff = 0;
    for (unsigned i = 0; i < PROTO_GAIN_DIGEST_BYTES; ++i) diff |= (uint8_t)(d[i] ^ e->digest[i]);
    return diff == 0 ? 0 : -1;
}
