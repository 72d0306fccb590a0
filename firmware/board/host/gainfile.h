/* gainfile.h: the runner reads the ordinary gain-set file (gains/sets/NAME.toml) into a gains_set_t. */
#ifndef AEROCTL_GAINFILE_H
#define AEROCTL_GAINFILE_H

#include <stddef.h>

#include "gains.h"

/*
 * The file aeroctl design writes (gains/README.md), read with toml++ (gainfile.cpp): [meta]
 * format, name, n_states, tick_hz; every [[entry]]'s airspeeds, Phi/Gamma/L/C/K (float64 in
 * the file, float32 in the firmware, rounded to nearest), [entry.q] formats and
 * [entry.quantised] int32 matrices. The set hash is the SHA-256 of the file's bytes, as the
 * ground station uploads it. The reader recomputes the quantised matrices with the firmware's
 * own quantiser (gains_entry_finalize) and refuses the file if they differ from the design
 * tool's: the two implementations of round-to-nearest must agree bit for bit. The file's
 * content hash ([hash]) is the ground station's check (aeroctl.gainset, before it runs the
 * runner). Returns 0, or -1 with a one-line message naming the file and the key in err.
 */
#ifdef __cplusplus
extern "C" {
#endif
int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen);
#ifdef __cplusplus
}
#endif

#endif
