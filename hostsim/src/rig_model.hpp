// Rig model file (gains/models/*.toml) read into plain SI parameters for the plant simulator.
#pragma once

#include <string>
#include <vector>

namespace hostsim
{

// Everything from the model file; names follow its keys (units in the names). Angles that the
// file gives in degrees are kept in degrees here and converted where used.
struct RigParams {
    double semichord_m, span_m, elastic_axis_a, flap_hinge_c;
    double density_kg_m3;
    double plunge_mass_kg, wing_mass_kg, cg_aft_of_leading_edge_m, pitch_inertia_kg_m2;
    double plunge_stiffness_n_per_m, plunge_damping_kg_per_s;
    double pitch_stiffness_nm_per_rad, pitch_damping_kg_m2_per_s;
    double cam_k0_nm_per_rad;
    std::vector<double> cam_poly;
    double plunge_coulomb_n, pitch_coulomb_nm;
    double jones_amplitudes[2], jones_poles[2];
    double servo_wn_rad_s, servo_zeta, servo_travel_deg, servo_rate_limit_rad_s;
    double servo_resolution_deg, servo_pwm_frame_hz, pulse_neutral_us, pulse_us_per_deg;
    double plunge_travel_m, pitch_travel_deg, stall_positive_deg, stall_negative_deg;
    double pitch_counts_per_rev, plunge_m_per_count;
};

// Parses and validates the file. Returns false with a one-line reason in `err` naming the key.
// The file is the TOML, or its runner form (aeroctl.simrun.write_runner_model), recognised by
// its first byte 0x89 (no UTF-8 text starts so): the model's numbers without the TOML parse,
// all little-endian: magic "\x89AGMRUN\n", u32 version (1), u32 file length, u32 item count,
// then per key of every top-level table u8 kind (0 a number, 1 an array of numbers, 2
// anything else), u8 name length, the name "table.key", u32 value count, the values as f64;
// last, the CRC-32 (IEEE) of every byte before it. A wrong version, length or CRC, a repeated
// or malformed item is refused; the values then take every check the TOML's take, with the
// same messages (a hand-edited file is refused or simulates what it says).
bool load_rig_model(const std::string &path, RigParams &out, std::string &err);

} // namespace hostsim
