/* The small stable 2-state gain entry the link tests and the rig fuzzer send on the wire: a
 * damped pair observed in both outputs (Phi - L C and Phi - Gamma K Schur), Q formats that hold
 * it. The caller sets seq and the digest (proto_gain_entry_digest) when it needs them. */
#ifndef WIRE_ENTRY_H
#define WIRE_ENTRY_H

#include <stdint.h>
#include <string.h>

#include "proto_gain.h"

static inline void wire_entry_fill(aeroctl_msgs_gain_entry_t *e, const char name[4], uint8_t hash_byte, int16_t index,
                                   int16_t count, float lo, float hi, float tick_hz)
{
    memset(e, 0, sizeof *e);
    memset(e->set_hash, hash_byte, sizeof e->set_hash);
    memcpy(e->set_name, name, 4);
    e->entry_index = index;
    e->entry_count = count;
    e->n_states = 2;
    e->airspeed_lo_m_s = lo;
    e->airspeed_hi_m_s = hi;
    e->design_airspeed_m_s = 0.5f * (lo + hi);
    e->tick_rate_hz = tick_hz;
    e->Phi[0] = 0.9f;
    e->Phi[1] = 0.01f;
    e->Phi[17] = 0.8f;
    e->Gamma[0] = 0.01f;
    e->Gamma[1] = 0.02f;
    e->L[0] = 0.1f;
    e->L[3] = 0.1f;
    e->C[0] = 1.0f;
    e->C[17] = 1.0f;
    e->K[0] = 0.5f;
    e->K[1] = 0.25f;
    e->phi_frac_bits = 30;
    e->gamma_frac_bits = 30;
    e->l_frac_bits = 30;
    e->c_frac_bits = 30;
    e->k_frac_bits = 30;
    e->x_frac_bits = 24;
    e->y_frac_bits = 26;
    e->u_frac_bits = 26;
}

#endif
