// gainfile.cpp: the runner reads the ordinary gain-set file (gains/sets/*.toml, format
// aeroctl-gainset-1) with toml++, the same parser hostsim reads the rig model with.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
// Floats through std::from_chars, not an istringstream per value (the same correctly rounded
// doubles; the stream's locale set-up was most of a runner's start-up). Every file that
// includes toml++ sets it, so the parser's inline functions agree across the program.
#define TOML_FLOAT_CHARCONV 1
#include <toml++/toml.h>
#include <vector>

extern "C" {
#include "gainfile.h"
#include "sha256.h"
}

namespace
{

constexpr size_t kMaxFileBytes = 4u << 20;

struct Reader {
    std::string where; // "gain file PATH: [[entry]] 0"
    std::string err;

    bool fail(const std::string &what)
    {
        if (err.empty()) err = where + ": " + what;
        return false;
    }
    bool number(const toml::table &t, const char *key, double &out)
    {
        const toml::node *n = t.get(key);
        if (n != nullptr && n->is_floating_point())
            out = n->as_floating_point()->get();
        else if (n != nullptr && n->is_integer())
            out = static_cast<double>(n->as_integer()->get());
        else
            return fail(std::string(key) + " missing or not a number");
        return std::isfinite(out) || fail(std::string(key) + " must be finite");
    }
    bool integer(const toml::table &t, const char *key, long long lo, long long hi, long long &out)
    {
        const toml::node *n = t.get(key);
        if (n == nullptr || !n->is_integer()) return fail(std::string(key) + " missing or not an integer");
        out = n->as_integer()->get();
        return (out >= lo && out <= hi) ||
            fail(std::string(key) + " must be in " + std::to_string(lo) + ".." + std::to_string(hi));
    }
    // A rows x cols matrix (rows == 0: a vector of cols) of numbers (ints: `as_int`) into v.
    bool matrix(const toml::table &t, const char *key, size_t rows, size_t cols, bool as_int, std::vector<double> &v)
    {
        v.clear();
        const toml::array *a = t.get_as<toml::array>(key);
        const size_t outer = rows ? rows : cols;
        if (a == nullptr || a->size() != outer)
            return fail(std::string(key) + " must be an array of " + std::to_string(outer));
        for (const toml::node &row : *a) {
            const toml::array *r = rows ? row.as_array() : nullptr;
            if (rows && (r == nullptr || r->size() != cols))
                return fail(std::string(key) + " must have rows of " + std::to_string(cols));
            auto take = [&](const toml::node &e) {
                if (as_int && e.is_integer())
                    v.push_back(static_cast<double>(e.as_integer()->get()));
                else if (!as_int && e.is_floating_point())
                    v.push_back(e.as_floating_point()->get());
                else if (!as_int && e.is_integer())
                    v.push_back(static_cast<double>(e.as_integer()->get()));
                else
                    return fail(std::string(key) + (as_int ? " must hold integers" : " must hold numbers"));
                return std::isfinite(v.back()) || fail(std::string(key) + " must be finite");
            };
            if (rows) {
                for (const toml::node &e : *r)
                    if (!take(e)) return false;
            } else if (!take(row)) {
                return false;
            }
        }
        return true;
    }
};

// The entry's matrices into padded row-major arrays (gains.h: the quantised copies' layout; the
// floats' Phi and L go to the store's columns through gains_entry_set_rows); T = int32_t for the
// quantised copies, else the float32 values.
template <typename T> void place(const std::vector<double> *m, size_t n, T *Phi, T *Gamma, T *L, T *C, T *K)
{
    const size_t NS = GAINS_MAX_STATES, NO = GAINS_N_OUT;
    for (size_t i = 0; i < n; ++i) {
        for (size_t j = 0; j < n; ++j) Phi[i * NS + j] = static_cast<T>(m[0][i * n + j]);
        Gamma[i] = static_cast<T>(m[1][i]);
        K[i] = static_cast<T>(m[4][i]);
        for (size_t o = 0; o < NO; ++o) {
            L[i * NO + o] = static_cast<T>(m[2][i * NO + o]);
            C[o * NS + i] = static_cast<T>(m[3][o * n + i]);
        }
    }
}

bool read_entry(Reader &r, const toml::table &t, size_t n, double tick_hz, gains_entry_t *e)
{
    static const char *const keys[5] = {"Phi", "Gamma", "L", "C", "K"};
    const size_t rows[5] = {n, 0, n, GAINS_N_OUT, 0}, cols[5] = {n, n, GAINS_N_OUT, n, n};
    double lo = 0, hi = 0, design = 0;
    if (!r.number(t, "airspeed_lo_mps", lo) || !r.number(t, "airspeed_hi_mps", hi) ||
        !r.number(t, "design_airspeed_mps", design))
        return false;
    std::memset(e, 0, sizeof *e);
    e->n_states = static_cast<uint16_t>(n);
    e->airspeed_lo_m_s = static_cast<float>(lo);
    e->airspeed_hi_m_s = static_cast<float>(hi);
    e->design_airspeed_m_s = static_cast<float>(design);
    e->tick_hz = static_cast<float>(tick_hz);
    std::vector<double> m[5], mq[5];
    const toml::table *q = t.get_as<toml::table>("q");
    const toml::table *quant = t.get_as<toml::table>("quantised");
    if (q == nullptr || quant == nullptr) return r.fail("[entry.q] and [entry.quantised] are required");
    for (int k = 0; k < 5; ++k)
        if (!r.matrix(t, keys[k], rows[k], cols[k], false, m[k]) ||
            !r.matrix(*quant, keys[k], rows[k], cols[k], true, mq[k]))
            return false;
    int8_t *fmt[8] = {&e->q.phi, &e->q.gamma, &e->q.l, &e->q.c, &e->q.k, &e->q.x, &e->q.y, &e->q.u};
    static const char *const qkeys[8] = {"phi", "gamma", "l", "c", "k", "x", "y", "u"};
    for (int k = 0; k < 8; ++k) {
        long long v = 0;
        if (!r.integer(*q, qkeys[k], 0, 31, v)) return false;
        *fmt[k] = static_cast<int8_t>(v);
    }
    float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES] = {}, L[GAINS_MAX_STATES * GAINS_N_OUT] = {};
    place<float>(m, n, Phi, e->Gamma, L, e->C, e->K);
    gains_entry_set_rows(e, Phi, L); // the store holds Phi and L by columns (gains.h)
    static gains_entry_t want;
    want = *e;
    place<int32_t>(mq, n, want.Phi_q, want.Gamma_q, want.L_q, want.C_q, want.K_q);
    int rc = gains_entry_finalize(e);
    if (rc != 0) return r.fail(gains_err_names[-rc]);
    if (std::memcmp(e->Phi_q, want.Phi_q, sizeof e->Phi_q) ||
        std::memcmp(e->Gamma_q, want.Gamma_q, sizeof e->Gamma_q) || std::memcmp(e->L_q, want.L_q, sizeof e->L_q) ||
        std::memcmp(e->C_q, want.C_q, sizeof e->C_q) || std::memcmp(e->K_q, want.K_q, sizeof e->K_q))
        return r.fail("the firmware's quantised matrices differ from the design tool's");
    return true;
}

} // namespace

extern "C" int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen)
{
    Reader r{std::string("gain file ") + path, {}};
    auto done = [&](bool ok) {
        if (!ok) std::snprintf(err, errlen, "%s", r.err.c_str());
        return ok ? 0 : -1;
    };
    std::ifstream f(path, std::ios::binary);
    if (!f) return done(r.fail(std::strerror(errno)));
    std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    if (text.size() > kMaxFileBytes) return done(r.fail("larger than 4 MiB"));
    std::memset(out, 0, sizeof *out);
    sha256(text.data(), text.size(), out->hash); // the set hash: SHA-256 of the file's bytes
    toml::table root;
    try {
        root = toml::parse(text, std::string_view(path));
    } catch (const toml::parse_error &e) {
        std::ostringstream s;
        s << "not valid TOML: " << e.description() << " (line " << e.source().begin.line << ")";
        return done(r.fail(s.str()));
    }
    const toml::table *meta = root.get_as<toml::table>("meta");
    if (meta == nullptr) return done(r.fail("missing [meta]"));
    const std::string format = meta->get_as<std::string>("format") ? **meta->get_as<std::string>("format") : "";
    if (format != "aeroctl-gainset-1") return done(r.fail("[meta] format must be aeroctl-gainset-1"));
    const toml::value<std::string> *name = meta->get_as<std::string>("name");
    if (name == nullptr || name->get().empty() || name->get().size() >= GAINS_NAME_LEN)
        return done(r.fail("[meta] name must be 1.." + std::to_string(GAINS_NAME_LEN - 1) + " bytes"));
    std::memcpy(out->name, name->get().data(), name->get().size());
    long long n = 0;
    double tick_hz = 0;
    r.where += ": [meta]";
    if (!r.integer(*meta, "n_states", 1, GAINS_MAX_STATES, n) || !r.number(*meta, "tick_hz", tick_hz))
        return done(false);
    const toml::array *entries = root.get_as<toml::array>("entry");
    r.where = std::string("gain file ") + path;
    if (entries == nullptr || entries->empty() || entries->size() > GAINS_MAX_ENTRIES)
        return done(r.fail("needs 1.." + std::to_string(GAINS_MAX_ENTRIES) + " [[entry]] tables"));
    out->n_entries = static_cast<uint16_t>(entries->size());
    for (size_t i = 0; i < entries->size(); ++i) {
        const toml::table *t = (*entries)[i].as_table();
        r.where = std::string("gain file ") + path + ": [[entry]] " + std::to_string(i);
        if (t == nullptr) return done(r.fail("must be a table"));
        if (!read_entry(r, *t, static_cast<size_t>(n), tick_hz, &out->entry[i])) return done(false);
    }
    return done(true);
}
