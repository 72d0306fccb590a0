/* Integrity digest of a gain_entry_t, independent of the frame CRC (protocol/framing.md). */
#ifndef AEROCTL_PROTO_GAIN_H
#define AEROCTL_PROTO_GAIN_H

#include <stdint.h>

#include "aeroctl_msgs_gain_entry_t.h" /* generated: build/gen/lcm_c/ */

#define PROTO_GAIN_DIGEST_BYTES 32u

/* SHA-256 of the entry's numeric content in the documented little-endian layout
 * (set_hash, entry_index, entry_count, n_states, airspeeds, tick rate, frac bits, Phi,
 * Gamma, L, C, K). Same as aeroctl.link.messages.gain_entry_digest. */
void proto_gain_entry_digest(const aeroctl_msgs_gain_entry_t *e, uint8_t out[PROTO_GAIN_DIGEST_BYTES]);

/* 0 when e->digest matches the content, -1 otherwise. */
int proto_gain_entry_check_digest(const aeroctl_msgs_gain_entry_t *e);

#endif
