// Reads the rig model TOML with toml++: every key is required, typed and range-checked.
#include "rig_model.hpp"

#include <cmath>
#include <sstream>
// Floats through std::from_chars, not an istringstream per value (the same correctly rounded
// doubles; the stream's locale set-up was most of a runner's start-up). Every file that
// includes toml++ sets it, so the parser's inline functions agree across the program.
#define TOML_FLOAT_CHARCONV 1
#include <toml++/toml.h>

namespace hostsim
{
namespace
{

struct Reader {
    const toml::table &root;
    std::string err;

    const toml::node *find(const char *table, const char *key)
    {
        if (!err.empty()) return nullptr;
        const toml::node *t = root.get(table);
        if (t == nullptr || !t->is_table()) {
            err = std::string("missing table [") + table + "] (needed for key " + key + ")";
            return nullptr;
        }
        const toml::node *n = t->as_table()->get(key);
        if (n == nullptr) err = std::string("missing key [") + table + "] " + key;
        return n;
    }
    void wrong(const char *table, const char *key, const char *what)
    {
        if (err.empty()) err = std::string("key [") + table + "] " + key + ": " + what;
    }
    // A number (integer or float); `ok(v)` is the range condition, `range` says it in words.
    double num(const char *table, const char *key, bool (*ok)(double), const char *range)
    {
        const toml::node *n = find(table, key);
        if (n == nullptr) return 0.0;
        double v;
        if (n->is_floating_point())
            v = n->as_floating_point()->get();
        else if (n->is_integer())
            v = static_cast<double>(n->as_integer()->get());
        else {
            wrong(table, key, "must be a number");
            return 0.0;
        }
        if (!std::isfinite(v) || !ok(v)) {
            wrong(table, key, range);
            return 0.0;
        }
        return v;
    }
    std::vector<double> arr(const char *table, const char *key, size_t min_len, size_t max_len)
    {
        std::vector<double> v;
        const toml::node *n = find(table, key);
        if (n == nullptr) return v;
        const toml::array *a = n->as_array();
        if (a == nullptr) {
            wrong(table, key, "must be an array of numbers");
            return v;
        }
        for (const toml::node &e : *a) {
            if (e.is_floating_point())
                v.push_back(e.as_floating_point()->get());
            else if (e.is_integer())
                v.push_back(static_cast<double>(e.as_integer()->get()));
            else {
                wrong(table, key, "must be an array of numbers");
                return {};
            }
            if (!std::isfinite(v.back())) {
                wrong(table, key, "must be finite");
                return {};
            }
        }
        if (v.size() < min_len || v.size() > max_len) {
            std::ostringstream s;
            if (min_len == max_len)
                s << "must have " << min_len << " entries";
            else
                s << "must have " << min_len << ".." << max_len << " entries";
            wrong(table, key, s.str().c_str());
            return {};
        }
        return v;
    }
};

bool pos(double v) { return v > 0.0; }
bool nonneg(double v) { return v >= 0.0; }
bool any(double) { return true; }
bool unit_open(double v) { return v > -1.0 && v < 1.0; }

} // namespace

bool load_rig_model(const std::string &path, RigParams &p, std::string &err)
{
    toml::table root;
    try {
        root = toml::parse_file(path);
    } catch (const toml::parse_error &e) {
        std::ostringstream s;
        s << "model file '" << path << "': " << e.description();
        const auto &b = e.source().begin;
        if (b.line > 0) s << " (line " << b.line << ")";
        err = s.str();
        return false;
    } catch (const std::exception &e) {
        err = "model file '" + path + "': " + e.what();
        return false;
    }
    Reader r{root, {}};
    p.semichord_m = r.num("geometry", "semichord_m", pos, "must be > 0");
    p.span_m = r.num("geometry", "span_m", pos, "must be > 0");
    p.elastic_axis_a = r.num("geometry", "elastic_axis_a", unit_open, "must be in (-1, 1)");
    p.flap_hinge_c = r.num("geometry", "flap_hinge_c", unit_open, "must be in (-1, 1)");
    p.density_kg_m3 = r.num("air", "density_kg_m3", nonneg, "must be >= 0");
    p.plunge_mass_kg = r.num("structure", "plunge_mass_kg", pos, "must be > 0");
    p.wing_mass_kg = r.num("structure", "wing_mass_kg", nonneg, "must be >= 0");
    p.cg_aft_of_leading_edge_m = r.num("structure", "cg_aft_of_leading_edge_m", any, "");
    p.pitch_inertia_kg_m2 = r.num("structure", "pitch_inertia_kg_m2", pos, "must be > 0");
    p.plunge_stiffness_n_per_m = r.num("structure", "plunge_stiffness_n_per_m", pos, "must be > 0");
    p.plunge_damping_kg_per_s = r.num("structure", "plunge_damping_kg_per_s", nonneg, "must be >= 0");
    p.pitch_stiffness_nm_per_rad = r.num("structure", "pitch_stiffness_nm_per_rad", pos, "must be > 0");
    p.pitch_damping_kg_m2_per_s = r.num("structure", "pitch_damping_kg_m2_per_s", nonneg, "must be >= 0");
    p.cam_k0_nm_per_rad = r.num("cam", "nonlinear_k0_nm_per_rad", pos, "must be > 0");
    p.cam_poly = r.arr("cam", "nonlinear_poly", 1, 16);
    p.plunge_coulomb_n = r.num("friction", "plunge_coulomb_n", nonneg, "must be >= 0");
    p.pitch_coulomb_nm = r.num("friction", "pitch_coulomb_nm", nonneg, "must be >= 0");
    std::vector<double> ja = r.arr("aero", "jones_amplitudes", 2, 2);
    std::vector<double> jp = r.arr("aero", "jones_poles", 2, 2);
    p.servo_wn_rad_s = r.num("servo", "natural_freq_rad_per_s", pos, "must be > 0");
    p.servo_zeta = r.num("servo", "damping_ratio", pos, "must be > 0");
    p.servo_travel_deg = r.num("servo", "travel_deg", pos, "must be > 0");
    p.servo_rate_limit_rad_s = r.num("servo", "rate_limit_rad_per_s", pos, "must be > 0");
    p.servo_resolution_deg = r.num("servo", "command_resolution_deg", nonneg, "must be >= 0");
    p.servo_pwm_frame_hz = r.num("servo", "pwm_frame_hz", pos, "must be > 0");
    p.pulse_neutral_us = r.num("servo", "pulse_neutral_us", pos, "must be > 0");
    p.pulse_us_per_deg = r.num(
        "servo", "pulse_us_per_deg", [](double v) { return v != 0.0; }, "must be non-zero");
    p.plunge_travel_m = r.num("limits", "plunge_travel_m", pos, "must be > 0");
    p.pitch_travel_deg = r.num("limits", "pitch_travel_deg", pos, "must be > 0");
    p.stall_positive_deg = r.num("limits", "stall_positive_deg", pos, "must be > 0");
    p.stall_negative_deg = r.num("limits", "stall_negative_deg", pos, "must be > 0");
    p.pitch_counts_per_rev = r.num("encoders", "pitch_counts_per_rev", pos, "must be > 0");
    p.plunge_m_per_count = r.num("encoders", "plunge_m_per_count", pos, "must be > 0");
    if (r.err.empty() && !(p.flap_hinge_c > p.elastic_axis_a))
        r.err = "key [geometry] flap_hinge_c: must lie aft of elastic_axis_a";
    if (r.err.empty()) {
        for (int i = 0; i < 2; ++i) {
            p.jones_amplitudes[i] = ja[i];
            p.jones_poles[i] = jp[i];
            if (!(jp[i] > 0.0)) r.err = "key [aero] jones_poles: must be > 0";
        }
    }
    if (!r.err.empty()) {
        err = "model file '" + path + "': " + r.err;
        return false;
    }
    return true;
}

} // namespace hostsim
