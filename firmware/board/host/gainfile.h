/* gainfile.h: the runner reads the ordinary gain-set file (gains/sets/NAME.toml), or its runner form, into a gains_set_t. */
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
 *
 * The runner form (aeroctl.simrun.write_runner_gains, recognised by its first byte 0x89, which
 * no UTF-8 text starts with): the same numbers without the TOML parse, all little-endian:
 *   magic "\x89AGSRUN\n", u32 version (1), u32 file length, set hash[32] (the SHA-256 of the
 *   TOML file's bytes, as aeroctl hashed them: the runner reports it, as the firmware reports
 *   the hash an upload carried), name[32] (1..31 bytes, zero-padded), u32 n_states,
 *   u32 n_entries, f64 tick_hz; per entry f64 airspeed_lo/hi/design, i32 formats phi gamma l
 *   c k x y u, the five matrices Phi Gamma L C K as f64 (row-major, the TOML's shapes), then
 *   their quantised copies as i32; last, the CRC-32 (IEEE) of every byte before it.
 * A wrong version, a length or CRC mismatch or trailing bytes are refused; the values then go
 * through every check the TOML's go through (finite, formats 0..31, the firmware's quantiser
 * agrees), so a hand-edited file is refused or flies what it says, as an edited TOML would.
 */
#ifdef __cplusplus
extern "C" {
#endif
int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen);
#ifdef __cplusplus
}
#endif

#endif
