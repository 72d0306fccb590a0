/* gainfile.h: read a gain set in the runner's binary form (written by aeroctl from a gain-set file). */
#ifndef AEROCTL_GAINFILE_H
#define AEROCTL_GAINFILE_H

#include <stddef.h>

#include "gains.h"

/*
 * File layout, little-endian:
 *   "AEROGNS1"                    8 bytes
 *   name[32], hash[32]            set name (NUL padded) and the gain file's SHA-256
 *   n_entries u16, reserved u16 (0)
 *   n_entries x GAINS_ENTRY_WIRE_BYTES: each entry in the canonical byte form of gains.h
 *   (floats, formats and the quantised int32 matrices as the design tool computed them).
 * The reader recomputes the quantised matrices with the firmware's own quantiser
 * (gains_entry_finalize) and refuses the file if they differ from the design tool's: the two
 * implementations of round-to-nearest must agree bit for bit.
 */
int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen);

#endif
