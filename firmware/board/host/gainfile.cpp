// gainfile.cpp: the runner reads the ordinary gain-set file (gains/sets/*.toml, format
// aeroctl-gainset-1) with toml++, the same parser hostsim reads the rig model with, or the
// runner form of it that aeroctl writes (gainfile.h): the same values, checked the same way.
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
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

// One entry's values as the file holds them (the TOML's numbers as doubles, or the runner
// form's): what build_entry() turns into the firmware's entry, whichever file they came from.
struct EntryValues {
    double lo = 0, hi = 0, design = 0;
    std::vector<double> m[5], mq[5]; // Phi, Gamma, L, C, K: the floats and the quantised copies
    long long q[8] = {};             // phi, gamma, l, c, k, x, y, u
};

constexpr const char *kMatKeys[5] = {"Phi", "Gamma", "L", "C", "K"};

bool toml_entry(Reader &r, const toml::table &t, size_t n, EntryValues &v)
{
    const size_t rows[5] = {n, 0, n, GAINS_N_OUT, 0}, cols[5] = {n, n, GAINS_N_OUT, n, n};
    if (!r.number(t, "airspeed_lo_mps", v.lo) || !r.number(t, "airspeed_hi_mps", v.hi) ||
        !r.number(t, "design_airspeed_mps", v.design))
        return false;
    const toml::table *q = t.get_as<toml::table>("q");
    const toml::table *quant = t.get_as<toml::table>("quantised");
    if (q == nullptr || quant == nullptr) return r.fail("[entry.q] and [entry.quantised] are required");
    for (int k = 0; k < 5; ++k)
        if (!r.matrix(t, kMatKeys[k], rows[k], cols[k], false, v.m[k]) ||
            !r.matrix(*quant, kMatKeys[k], rows[k], cols[k], true, v.mq[k]))
            return false;
    static const char *const qkeys[8] = {"phi", "gamma", "l", "c", "k", "x", "y", "u"};
    for (int k = 0; k < 8; ++k)
        if (!r.integer(*q, qkeys[k], 0, 31, v.q[k])) return false;
    return true;
}

// The firmware's entry from the file's values: float32 rounded to nearest, the store's layout,
// then the firmware's own quantiser, whose result must be the file's quantised copy.
bool build_entry(Reader &r, const EntryValues &v, size_t n, double tick_hz, gains_entry_t *e)
{
    std::memset(e, 0, sizeof *e);
    e->n_states = static_cast<uint16_t>(n);
    e->airspeed_lo_m_s = static_cast<float>(v.lo);
    e->airspeed_hi_m_s = static_cast<float>(v.hi);
    e->design_airspeed_m_s = static_cast<float>(v.design);
    e->tick_hz = static_cast<float>(tick_hz);
    int8_t *fmt[8] = {&e->q.phi, &e->q.gamma, &e->q.l, &e->q.c, &e->q.k, &e->q.x, &e->q.y, &e->q.u};
    for (int k = 0; k < 8; ++k) *fmt[k] = static_cast<int8_t>(v.q[k]);
    float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES] = {}, L[GAINS_MAX_STATES * GAINS_N_OUT] = {};
    place<float>(v.m, n, Phi, e->Gamma, L, e->C, e->K);
    gains_entry_set_rows(e, Phi, L); // the store holds Phi and L by columns (gains.h)
    static gains_entry_t want;
    want = *e;
    place<int32_t>(v.mq, n, want.Phi_q, want.Gamma_q, want.L_q, want.C_q, want.K_q);
    int rc = gains_entry_finalize(e);
    if (rc != 0) return r.fail(gains_err_names[-rc]);
    if (std::memcmp(e->Phi_q, want.Phi_q, sizeof e->Phi_q) ||
        std::memcmp(e->Gamma_q, want.Gamma_q, sizeof e->Gamma_q) || std::memcmp(e->L_q, want.L_q, sizeof e->L_q) ||
        std::memcmp(e->C_q, want.C_q, sizeof e->C_q) || std::memcmp(e->K_q, want.K_q, sizeof e->K_q))
        return r.fail("the firmware's quantised matrices differ from the design tool's");
    return true;
}

// ---- the runner form (gainfile.h): fixed little-endian layout, CRC-32 at the end ----------

constexpr unsigned char kRunMagic[8] = {0x89, 'A', 'G', 'S', 'R', 'U', 'N', '\n'};
constexpr uint32_t kRunVersion = 1;
constexpr size_t kRunHeaderBytes = 8 + 4 + 4 + GAINS_HASH_LEN + GAINS_NAME_LEN + 4 + 4 + 8;

// CRC-32 (IEEE 802.3, reflected, as gains_crc32) by a 256-entry table.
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

uint32_t crc32_of(const unsigned char *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) c = kCrc32.t[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
    return ~c;
}

// Bounds-checked little-endian reads from the file's bytes.
struct Bytes {
    const unsigned char *p;
    size_t n, at = 0;
    bool take(size_t k) { return k <= n - at ? (at += k, true) : false; }
    uint32_t u32(size_t off) const
    {
        return static_cast<uint32_t>(p[off]) | static_cast<uint32_t>(p[off + 1]) << 8 |
            static_cast<uint32_t>(p[off + 2]) << 16 | static_cast<uint32_t>(p[off + 3]) << 24;
    }
    double f64(size_t off) const
    {
        uint64_t v = 0;
        for (int k = 7; k >= 0; --k) v = v << 8 | p[off + static_cast<size_t>(k)];
        double d;
        std::memcpy(&d, &v, sizeof d);
        return d;
    }
};

// Entry i of the runner form: lo, hi, design (f64), the 8 formats (i32), the float matrices
// (f64, row-major, the TOML's shapes) and the quantised copies (i32, the same shapes).
bool run_entry(Reader &r, Bytes &b, size_t n, EntryValues &v)
{
    const size_t len[5] = {n * n, n, n * GAINS_N_OUT, GAINS_N_OUT * n, n};
    size_t total = 0;
    for (size_t k = 0; k < 5; ++k) total += len[k];
    const size_t at = b.at;
    if (!b.take(3 * 8 + 8 * 4 + total * (8 + 4))) return r.fail("truncated");
    v.lo = b.f64(at);
    v.hi = b.f64(at + 8);
    v.design = b.f64(at + 16);
    static const char *const hdr[3] = {"airspeed_lo_mps", "airspeed_hi_mps", "design_airspeed_mps"};
    const double hv[3] = {v.lo, v.hi, v.design};
    for (int k = 0; k < 3; ++k)
        if (!std::isfinite(hv[k])) return r.fail(std::string(hdr[k]) + " must be finite");
    static const char *const qkeys[8] = {"phi", "gamma", "l", "c", "k", "x", "y", "u"};
    for (size_t k = 0; k < 8; ++k) {
        const int32_t q = static_cast<int32_t>(b.u32(at + 24 + 4 * k));
        if (q < 0 || q > 31) return r.fail(std::string("q ") + qkeys[k] + " must be in 0..31");
        v.q[k] = q;
    }
    size_t off = at + 24 + 32, qoff = off + total * 8;
    for (size_t k = 0; k < 5; ++k) {
        v.m[k].resize(len[k]);
        v.mq[k].resize(len[k]);
        for (size_t j = 0; j < len[k]; ++j, off += 8, qoff += 4) {
            v.m[k][j] = b.f64(off);
            if (!std::isfinite(v.m[k][j])) return r.fail(std::string(kMatKeys[k]) + " must be finite");
            v.mq[k][j] = static_cast<double>(static_cast<int32_t>(b.u32(qoff)));
        }
    }
    return true;
}

bool read_runner_form(Reader &r, const std::string &text, gains_set_t *out)
{
    Bytes b{reinterpret_cast<const unsigned char *>(text.data()), text.size()};
    r.where += " (runner form)";
    if (b.n < 12) return r.fail("truncated");
    const uint32_t version = b.u32(8);
    if (version != kRunVersion)
        return r.fail("version " + std::to_string(version) + ", this runner reads version " +
                      std::to_string(kRunVersion) + " (write it again with aeroctl)");
    if (b.n < kRunHeaderBytes + 4 || b.u32(12) != b.n) return r.fail("truncated or extended (length mismatch)");
    if (crc32_of(b.p, b.n - 4) != b.u32(b.n - 4)) return r.fail("corrupted (CRC-32 mismatch)");
    b.n -= 4; // the CRC is read
    b.at = 16;
    std::memcpy(out->hash, b.p + b.at, GAINS_HASH_LEN); // the set hash: SHA-256 of the TOML file's bytes
    b.at += GAINS_HASH_LEN;
    const unsigned char *nm = b.p + b.at;
    size_t nlen = 0;
    while (nlen < GAINS_NAME_LEN && nm[nlen] != 0) ++nlen;
    bool pad_zero = nlen < GAINS_NAME_LEN;
    for (size_t k = nlen; k < GAINS_NAME_LEN; ++k) pad_zero = pad_zero && nm[k] == 0;
    if (nlen == 0 || !pad_zero)
        return r.fail("name must be 1.." + std::to_string(GAINS_NAME_LEN - 1) + " bytes, zero-padded");
    std::memcpy(out->name, nm, nlen);
    b.at += GAINS_NAME_LEN;
    const uint32_t n = b.u32(b.at), n_entries = b.u32(b.at + 4);
    const double tick_hz = b.f64(b.at + 8);
    b.at += 16;
    if (n < 1 || n > GAINS_MAX_STATES) return r.fail("n_states must be in 1.." + std::to_string(GAINS_MAX_STATES));
    if (!std::isfinite(tick_hz)) return r.fail("tick_hz must be finite");
    if (n_entries < 1 || n_entries > GAINS_MAX_ENTRIES)
        return r.fail("needs 1.." + std::to_string(GAINS_MAX_ENTRIES) + " entries");
    out->n_entries = static_cast<uint16_t>(n_entries);
    const std::string where = r.where;
    EntryValues v;
    for (uint32_t i = 0; i < n_entries; ++i) {
        r.where = where + ": entry " + std::to_string(i);
        if (!run_entry(r, b, n, v) || !build_entry(r, v, n, tick_hz, &out->entry[i])) return false;
    }
    r.where = where;
    if (b.at != b.n) return r.fail("bytes after the last entry");
    return true;
}

// The set from the file's bytes (either form); the path names the file in messages only.
bool parse_text(Reader &r, const std::string &text, gains_set_t *out, const char *path)
{
    std::memset(out, 0, sizeof *out);
    if (text.size() >= sizeof kRunMagic && std::memcmp(text.data(), kRunMagic, sizeof kRunMagic) == 0)
        return read_runner_form(r, text, out);
    sha256(text.data(), text.size(), out->hash); // the set hash: SHA-256 of the file's bytes
    toml::table root;
    try {
        root = toml::parse(text, std::string_view(path));
    } catch (const toml::parse_error &e) {
        std::ostringstream s;
        s << "not valid TOML: " << e.description() << " (line " << e.source().begin.line << ")";
        return r.fail(s.str());
    }
    const toml::table *meta = root.get_as<toml::table>("meta");
    if (meta == nullptr) return r.fail("missing [meta]");
    const std::string format = meta->get_as<std::string>("format") ? **meta->get_as<std::string>("format") : "";
    if (format != "aeroctl-gainset-1") return r.fail("[meta] format must be aeroctl-gainset-1");
    const toml::value<std::string> *name = meta->get_as<std::string>("name");
    if (name == nullptr || name->get().empty() || name->get().size() >= GAINS_NAME_LEN)
        return r.fail("[meta] name must be 1.." + std::to_string(GAINS_NAME_LEN - 1) + " bytes");
    std::memcpy(out->name, name->get().data(), name->get().size());
    long long n = 0;
    double tick_hz = 0;
    r.where += ": [meta]";
    if (!r.integer(*meta, "n_states", 1, GAINS_MAX_STATES, n) || !r.number(*meta, "tick_hz", tick_hz)) return false;
    const toml::array *entries = root.get_as<toml::array>("entry");
    r.where = std::string("gain file ") + path;
    if (entries == nullptr || entries->empty() || entries->size() > GAINS_MAX_ENTRIES)
        return r.fail("needs 1.." + std::to_string(GAINS_MAX_ENTRIES) + " [[entry]] tables");
    out->n_entries = static_cast<uint16_t>(entries->size());
    for (size_t i = 0; i < entries->size(); ++i) {
        const toml::table *t = (*entries)[i].as_table();
        r.where = std::string("gain file ") + path + ": [[entry]] " + std::to_string(i);
        if (t == nullptr) return r.fail("must be a table");
        EntryValues v;
        if (!toml_entry(r, *t, static_cast<size_t>(n), v) ||
            !build_entry(r, v, static_cast<size_t>(n), tick_hz, &out->entry[i]))
            return false;
    }
    return true;
}

// Batch mode reads the same few files for many scenarios: the sets parsed from the last few
// distinct files, by their bytes (a parse is a function of the bytes alone), so a repeated
// file costs a read and a compare. A file that changed between scenarios is parsed again.
struct Parsed {
    std::string text;
    gains_set_t set;
};
constexpr size_t kCacheSets = 4;
std::unique_ptr<Parsed> cache[kCacheSets];
size_t cache_next = 0;

} // namespace

extern "C" int gainfile_read(const char *path, gains_set_t *out, char *err, size_t errlen)
{
    Reader r{std::string("gain file ") + path, {}};
    auto done = [&](bool ok) {
        if (!ok) std::snprintf(err, errlen, "%s", r.err.c_str());
        return ok ? 0 : -1;
    };
    std::string text;
    {
        std::FILE *f = std::fopen(path, "rb");
        if (f == nullptr) return done(r.fail(std::strerror(errno)));
        char buf[16384];
        size_t got;
        while ((got = std::fread(buf, 1, sizeof buf, f)) > 0 && text.size() <= kMaxFileBytes) text.append(buf, got);
        const int read_errno = std::ferror(f) ? errno : 0;
        std::fclose(f);
        if (read_errno) return done(r.fail(std::strerror(read_errno)));
    }
    if (text.size() > kMaxFileBytes) return done(r.fail("larger than 4 MiB"));
    for (const std::unique_ptr<Parsed> &c : cache)
        if (c && c->text == text) {
            *out = c->set;
            return 0;
        }
    if (!parse_text(r, text, out, path)) return done(false);
    std::unique_ptr<Parsed> c(new Parsed{std::move(text), *out});
    cache[cache_next] = std::move(c);
    cache_next = (cache_next + 1) % kCacheSets;
    return 0;
}
