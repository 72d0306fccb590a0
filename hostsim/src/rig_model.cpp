// Reads the rig model TOML with toml++: every key is required, typed and range-checked.
#include "rig_model.hpp"

#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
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

constexpr size_t kMaxFileBytes = 4u << 20;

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

// ---- the runner form (rig_model.hpp): the model's numbers by "table.key", CRC-32 at the end ----

constexpr unsigned char kRunMagic[8] = {0x89, 'A', 'G', 'M', 'R', 'U', 'N', '\n'};
constexpr uint32_t kRunVersion = 1;

struct Crc32Table {
    uint32_t t[256];
    constexpr Crc32Table() : t()
    {
        for (uint32_t i = 0; i < 256; ++i) {
            uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
            t[i] = c;
        }
    }
};
constexpr Crc32Table kCrc32;

uint32_t le32(const unsigned char *p)
{
    return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 | static_cast<uint32_t>(p[2]) << 16 |
        static_cast<uint32_t>(p[3]) << 24;
}

struct Item {
    std::string name; // "table.key"
    int kind;         // 0 a number, 1 an array of numbers, 2 anything else
    std::vector<double> v;
};

// The runner form's reader: find(), num() and arr() as Reader's, over the items.
struct RunReader {
    const std::vector<Item> &items;
    std::string err;

    const Item *find(const char *table, const char *key)
    {
        if (!err.empty()) return nullptr;
        const std::string t = std::string(table) + ".", k = t + key;
        bool has_table = false;
        for (const Item &it : items) {
            if (it.name == k) return &it;
            has_table = has_table || it.name.compare(0, t.size(), t) == 0;
        }
        err = has_table ? std::string("missing key [") + table + "] " + key
                        : std::string("missing table [") + table + "] (needed for key " + key + ")";
        return nullptr;
    }
    void wrong(const char *table, const char *key, const char *what)
    {
        if (err.empty()) err = std::string("key [") + table + "] " + key + ": " + what;
    }
    double num(const char *table, const char *key, bool (*ok)(double), const char *range)
    {
        const Item *it = find(table, key);
        if (it == nullptr) return 0.0;
        if (it->kind != 0 || it->v.size() != 1) {
            wrong(table, key, "must be a number");
            return 0.0;
        }
        const double v = it->v[0];
        if (!std::isfinite(v) || !ok(v)) {
            wrong(table, key, range);
            return 0.0;
        }
        return v;
    }
    std::vector<double> arr(const char *table, const char *key, size_t min_len, size_t max_len)
    {
        const Item *it = find(table, key);
        if (it == nullptr) return {};
        if (it->kind != 1) {
            wrong(table, key, "must be an array of numbers");
            return {};
        }
        for (double v : it->v)
            if (!std::isfinite(v)) {
                wrong(table, key, "must be finite");
                return {};
            }
        if (it->v.size() < min_len || it->v.size() > max_len) {
            std::ostringstream s;
            if (min_len == max_len)
                s << "must have " << min_len << " entries";
            else
                s << "must have " << min_len << ".." << max_len << " entries";
            wrong(table, key, s.str().c_str());
            return {};
        }
        return it->v;
    }
};

// The items of a runner form; false with the reason in err.
bool run_items(const std::string &text, std::vector<Item> &items, std::string &err)
{
    const unsigned char *p = reinterpret_cast<const unsigned char *>(text.data());
    size_t n = text.size();
    if (n < 12) return err = "truncated", false;
    const uint32_t version = le32(p + 8);
    if (version != kRunVersion)
        return err = "version " + std::to_string(version) + ", this build reads version " +
                   std::to_string(kRunVersion) + " (write it again with aeroctl)",
               false;
    if (n < 20 + 4 || le32(p + 12) != n) return err = "truncated or extended (length mismatch)", false;
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n - 4; ++i) c = kCrc32.t[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
    if (~c != le32(p + n - 4)) return err = "corrupted (CRC-32 mismatch)", false;
    n -= 4;
    const uint32_t count = le32(p + 16);
    size_t at = 20;
    for (uint32_t i = 0; i < count; ++i) {
        if (n - at < 2) return err = "truncated item", false;
        Item it;
        it.kind = p[at];
        const size_t len = p[at + 1];
        at += 2;
        if (it.kind > 2 || len == 0 || n - at < len + 4) return err = "bad item " + std::to_string(i), false;
        it.name.assign(reinterpret_cast<const char *>(p + at), len);
        at += len;
        const uint32_t nv = le32(p + at);
        at += 4;
        if (nv > 4096 || (n - at) / 8 < nv) return err = "bad item " + std::to_string(i), false;
        it.v.resize(nv);
        for (uint32_t j = 0; j < nv; ++j, at += 8) {
            uint64_t u = 0;
            for (int k = 7; k >= 0; --k) u = u << 8 | p[at + static_cast<size_t>(k)];
            std::memcpy(&it.v[j], &u, sizeof u);
        }
        for (const Item &o : items)
            if (o.name == it.name) return err = "item " + it.name + " twice", false;
        items.push_back(std::move(it));
    }
    if (at != n) return err = "bytes after the last item", false;
    return true;
}

// Every parameter through r.num and r.arr (the TOML's reader or the runner form's: the same
// checks and messages for both), then the checks across keys.
template <typename R> void fill(R &r, RigParams &p)
{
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
}

// The parameters from the file's bytes (either form); false with the reason in err.
bool parse_text(const std::string &path, const std::string &text, RigParams &p, std::string &err);

} // namespace

bool load_rig_model(const std::string &path, RigParams &p, std::string &err)
{
    std::string text;
    {
        std::FILE *f = std::fopen(path.c_str(), "rb");
        if (f == nullptr) {
            err = "model file '" + path + "': " + std::strerror(errno);
            return false;
        }
        char buf[8192];
        size_t got;
        while ((got = std::fread(buf, 1, sizeof buf, f)) > 0 && text.size() <= kMaxFileBytes) text.append(buf, got);
        const int read_errno = std::ferror(f) ? errno : 0;
        std::fclose(f);
        if (read_errno) {
            err = "model file '" + path + "': " + std::strerror(read_errno);
            return false;
        }
        if (text.size() > kMaxFileBytes) {
            err = "model file '" + path + "': larger than 4 MiB";
            return false;
        }
    }
    // A runner's batch reads the same few model files for many scenarios: the parameters of
    // the last few distinct files this thread read, by their bytes (a parse is a function of
    // the bytes alone; the path only names the file in messages).
    struct Parsed {
        std::string text;
        RigParams p;
    };
    thread_local Parsed cache[4];
    thread_local size_t cache_n = 0, cache_next = 0;
    for (size_t i = 0; i < cache_n; ++i)
        if (cache[i].text == text) {
            p = cache[i].p;
            return true;
        }
    if (!parse_text(path, text, p, err)) return false;
    cache[cache_next] = Parsed{std::move(text), p};
    cache_next = (cache_next + 1) % 4;
    if (cache_n < 4) ++cache_n;
    return true;
}

namespace
{

// fill() through either reader; false with the reader's reason after `where` in err.
template <typename R> bool filled(R &r, RigParams &p, const std::string &where, std::string &err)
{
    fill(r, p);
    if (r.err.empty()) return true;
    err = where + r.err;
    return false;
}

bool parse_text(const std::string &path, const std::string &text, RigParams &p, std::string &err)
{
    if (text.size() >= sizeof kRunMagic && std::memcmp(text.data(), kRunMagic, sizeof kRunMagic) == 0) {
        std::vector<Item> items;
        std::string why;
        if (!run_items(text, items, why)) {
            err = "model file '" + path + "' (runner form): " + why;
            return false;
        }
        RunReader r{items, {}};
        return filled(r, p, "model file '" + path + "' (runner form): ", err);
    }
    toml::table root;
    try {
        root = toml::parse(text, std::string_view(path));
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
    return filled(r, p, "model file '" + path + "': ", err);
}

} // namespace

} // namespace hostsim
