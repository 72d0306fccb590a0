// The rig simulator behind plant.h: RK4 integration of the aeroelastic section with servo,
// friction, cam, stops, disturbances and encoders. Where the right-hand side is affine over a
// sub-step the RK4 step is taken as cached matrices (Transition), elsewhere by its four stages.
//
// Modelling choices (documented here once):
// - Aerodynamics are always the linear Theodorsen/Jones model of aeroelastic.cpp, evaluated at
//   the instantaneous airspeed U(t) (dU/dt terms neglected). Structural nonlinearities are
//   added on top: the cam replaces k_a a by k0 sum_i poly_i a^i * a.
// - Servo (unless servo_ideal): the pulse is latched only at PWM frame edges t = k/frame_hz
//   (at the first RK4 sub-step boundary at or after the edge), converted to degrees, clamped to
//   +-travel, quantised to the command resolution. beta'' = wn^2 (beta_c - beta) - 2 zeta wn beta'
//   with beta' saturated at +-rate limit (acceleration outward is cut at the limit and beta' is
//   clamped after each sub-step) and beta held inside +-travel.
// - Coulomb friction with stiction (Karnopp-style, decided per sub-step so that the RK4 right-
//   hand side is smooth inside a sub-step): a sliding axis feels -F_c sign(v) with the sign
//   frozen over the sub-step; when v reaches or crosses zero the axis sticks (v = 0, a = 0) if
//   the force needed to hold it is at most F_c (static = kinetic magnitude), otherwise it slides
//   on. A stuck axis breaks away when its holding force exceeds F_c.
// - Hard stops are inelastic: after each sub-step a coordinate beyond its stop is put back on
//   the stop and its outward velocity is removed.
// - Gust: vertical velocity w (positive up) added to the 3/4-chord downwash, passed through the
//   Jones lag with two extra internal states. Impulse: rectangular generalised force.
#include <plant.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstring>
#include <new>
#include <string>
#include <vector>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "aeroelastic.hpp"
#include "rig_model.hpp"

namespace
{

using hostsim::Aeroelastic;
using hostsim::RigParams;
using hostsim::SecondOrder;
using Vec = Eigen::Matrix<double, 14, 1>; // 12 contract states + 2 gust lag states
// Two doubles in one SSE2/NEON register (GCC/Clang vector extension): the plunge and pitch
// rows of the right-hand side are the same operations in the same order, so computing them
// side by side gives the scalar code's results bit for bit at about half the instructions.
typedef double v2d __attribute__((vector_size(16)));
// Four at a time where the CPU has AVX (the transition step is built for both: transition_fn()).
typedef double v4d __attribute__((vector_size(32)));
typedef long long v2l __attribute__((vector_size(16)));
typedef int v2i __attribute__((vector_size(8)));
constexpr v2l kAbsMask = {0x7fffffffffffffffLL, 0x7fffffffffffffffLL}; // fabs of both lanes
// Both lanes of a comparison's mask set
inline bool all_lanes(v2l m)
{
#if defined(__SSE2__)
    return __builtin_ia32_movmskpd(reinterpret_cast<v2d>(m)) == 3;
#else
    return (m[0] & m[1]) != 0;
#endif
}

// |a| >= la or |b| >= lb in either lane (NaN: false, as the comparison), in one mask: written
// with the SSE2 intrinsics, as GCC's vector extension turns the OR of two comparisons into
// scalar code
inline bool any_abs_ge(v2d a, v2d la, v2d b, v2d lb)
{
#if defined(__SSE2__)
    const __m128d abs = _mm_castsi128_pd(_mm_set1_epi64x(0x7fffffffffffffffLL));
    return _mm_movemask_pd(_mm_or_pd(_mm_cmpge_pd(_mm_and_pd(a, abs), la), _mm_cmpge_pd(_mm_and_pd(b, abs), lb))) != 0;
#else
    return std::fabs(a[0]) >= la[0] || std::fabs(a[1]) >= la[1] || std::fabs(b[0]) >= lb[0] || std::fabs(b[1]) >= lb[1];
#endif
}

constexpr int kMaxDisturbances = 16;
constexpr int kMaxFaults = 8;
constexpr double kDeg = M_PI / 180.0;

struct Pulse {
    double t0_s, duration_s, a, b;
};
// A hand (plant_add_hand): grips at t0, pulls its spring target from the grip position to the
// goal along a half cosine over ramp_s, holds it there until t0 + ramp_s + hold_s, lets go.
struct Hand {
    double t0_s, ramp_s, hold_s, goal[2];
    bool gripped;
    double grip[2];
};
struct Fault {
    int channel;
    uint64_t at_tick, duration_ticks;
    int32_t jump_counts;
};

// Friction mode of one axis over a sub-step.
struct Friction {
    bool stuck[2];
    double dir[2]; // sliding direction (sign of velocity), 0 if none
};
static_assert(sizeof(Friction::stuck) == sizeof(uint16_t), "fast_tick() reads both stuck flags as one uint16_t");

// The loads at one airspeed in the form deriv() consumes: rows 0 (plunge) and 1 (pitch) of
// K, C, G and e_gust, the lag poles, and the servo row. Built from aero.at(U) when U changes
// (the airspeed is constant over most steps): a cache of the same values, not an
// approximation. Row 2 of K, C, G and e_gust is the servo's alone (the aerodynamic loads act
// on rows 0 and 1 only), so the servo row is its three coefficients.
struct Loads {
    double U;
    double K[2][3], C[2][3], G[2][6], e[2], F[2];
    double p[2], Ap[2];  // lag poles, Jones amplitude times pole
    double c0;           // Jones constant term 1 - sum A_i
    double F2, C22, K22; // servo row: beta'' = F2 cmd - C22 beta' - K22 beta
    // The same rows as columns of pairs {row 0, row 1} for deriv(), and the lag poles
    // negated in the order of the lag states: {-p0,-p0}, {-p0,-p1}, {-p1,-p1}, {-p0,-p1}.
    v2d Kc[3], Cc[3], Gc[6], ev, Fv, np[4];
};
// One RK4 step of the plant's 12 contract states, written as matrices: where the
// right-hand side is affine in the state over a step (airspeed constant over the step, no gust,
// impulse or hand, both axes sliding, the servo inside its rate and travel limits at every
// stage), the four stages of classic RK4 with step h reduce to
//   x+ = x + D x + Gc cmd + G0 f0 + G1 f1 + sum_i W_i n_i,
// D = P(hA) - I with P the RK4 polynomial I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24, Gc, G0, G1
// its input columns (the flap command and the two Coulomb forces, constant over the step), and
// W_i the columns through which the cam's nonlinear moment n_i = n(alpha_i) of stage i enters.
// The stage pitch angles alpha_i follow from row 4 of A and A^2 (the pitch acceleration), as
// RK4 forms them. It is the same step as deriv() x 4, not an approximation: only the rounding
// differs (~1e-16 relative per step). Built once per (airspeed, h).
struct Transition {
    double U = std::numeric_limits<double>::quiet_NaN(), h = 0.0;
    // Columns of 16 rows in four 4-wide vectors: rows 0-11 the states, row 12 the pitch
    // acceleration's part without n ((A x + c)_4), row 13 A row 4 applied to it
    // ((A (A x + c))_4 without n), rows 14, 15 zero. D: the 12 state columns; Gc, G0, G1: the
    // flap command and the two Coulomb forces; W: the four cam stages (rows 0-11 only).
    v4d D[12][4], Gc[4], G0[4], G1[4], W[4][3];
    double e4, aw4;   // how n enters rows 12 and 13
    double servo_inv; // 1 / (1 - h C22 - h^2 K22) (transition_step's servo bound), inf if not > 0
};
// The cam's moment beyond the linear spring, -(k0 sum_i c_i a^i - k) a as deriv() adds it to
// the pitch row, by Horner's rule over q_i = k0 c_i (q_0 - k).
struct Cam {
    double q[16];
    v2d q2[16]; // each q_i in both lanes (cam_moment2)
    int n = 0;
};
// Fused multiply-adds a b + c lane by lane, each rounded once (std::fma: exact in hardware and
// in libm, so every build and machine gets the same bits; built for FMA, GCC issues one vfmadd
// per vector). The transition's sums are explicit fused multiply-adds; the four-stage path
// (deriv()) keeps separate multiplies and adds (-ffp-contract=off).
inline v2d fma2(v2d a, v2d b, v2d c) { return v2d{std::fma(a[0], b[0], c[0]), std::fma(a[1], b[1], c[1])}; }
// c = a b + c in four lanes (by reference: a 32-byte vector argument changes the ABI without AVX)
__attribute__((always_inline)) inline void fmadd4(v4d &c, const v4d &a, double b)
{
    const v4d r = {std::fma(a[0], b, c[0]), std::fma(a[1], b, c[1]), std::fma(a[2], b, c[2]), std::fma(a[3], b, c[3])};
    c = r;
}
// Horner's rule over q[0..N-1] with N known at compile time (no loop bookkeeping), for two
// pitch angles at once (the two lanes of a v2d): the operations of the loop over a run-time N
// in the same order, lane by lane, each step one fused multiply-add.
template <int N> inline v2d horner2(const v2d *q, v2d a)
{
    v2d v = q[N - 1];
    for (int i = N - 2; i >= 0; --i) v = fma2(v, a, q[i]);
    return v;
}
// The cam's moment at two pitch angles, degree N known (1..8), or any degree (N = -1).
template <int N> __attribute__((always_inline)) inline v2d cam_moment2(const Cam &cm, v2d a)
{
    v2d v;
    if constexpr (N > 0) {
        v = horner2<N>(cm.q2, a);
    } else {
        v = cm.q2[cm.n - 1];
        for (int i = cm.n - 2; i >= 0; --i) v = fma2(v, a, cm.q2[i]);
    }
    return -(v * a);
}

// The transition step for a cam of degree N (N as in cam_moment2; 0: no cam): the body of
// transition_apply_base<N> and transition_apply_v3<N> (transition_fn()).
template <int N>
__attribute__((always_inline)) inline void transition_body(const Transition &T, double *xs, double cmd, double f0,
                                                           double f1, const Cam *cam, double hh, double *x_prev)
{
    const double h2 = 0.5 * hh;
    v2d n01 = {0.0, 0.0};
    if constexpr (N != 0) n01 = cam_moment2<N>(*cam, v2d{xs[1], std::fma(h2, xs[4], xs[1])});
    v4d a0[4], a1[4];
#pragma GCC unroll 4
    for (int p = 0; p < 4; ++p) {
        a0[p] = T.Gc[p] * cmd;
        fmadd4(a0[p], T.G0[p], f0);
        fmadd4(a0[p], T.G1[p], f1);
        fmadd4(a0[p], T.D[0][p], xs[0]);
        a1[p] = T.D[1][p] * xs[1];
    }
    // Column pairs in a loop GCC keeps rolled: unrolled, it computes one group of four rows
    // over all 12 columns at a time and spills the columns' broadcasts (~25 instructions more).
#pragma GCC unroll 1
    for (int j = 2; j < 12; j += 2) {
        const double xj = xs[j], xj1 = xs[j + 1];
        for (int p = 0; p < 4; ++p) fmadd4(a0[p], T.D[j][p], xj);
        for (int p = 0; p < 4; ++p) fmadd4(a1[p], T.D[j + 1][p], xj1);
    }
    v4d acc[3];
    for (int p = 0; p < 3; ++p) acc[p] = a0[p] + a1[p];
    if constexpr (N != 0) {
        // stage pitch angles as RK4 forms them: alpha_1 = x1, alpha_2 = x1 + h/2 x4,
        // alpha_3 = x1 + h/2 (x4 + h/2 k1_4), alpha_4 = x1 + h (x4 + h/2 k2_4)
        const v4d r3 = a0[3] + a1[3];
        const double l12 = r3[0], l13 = r3[1], n0 = n01[0], n1 = n01[1];
        const double k1 = std::fma(T.e4, n0, l12);
        const double k2 = std::fma(T.e4, n1, std::fma(h2, std::fma(T.aw4, n0, l13), l12));
        const v2d n23 = cam_moment2<N>(
            *cam, v2d{std::fma(h2, std::fma(h2, k1, xs[4]), xs[1]), std::fma(hh, std::fma(h2, k2, xs[4]), xs[1])});
        const double n2 = n23[0], n3 = n23[1];
#pragma GCC unroll 3
        for (int p = 0; p < 3; ++p) {
            fmadd4(acc[p], T.W[0][p], n0);
            fmadd4(acc[p], T.W[1][p], n1);
            fmadd4(acc[p], T.W[2][p], n2);
            fmadd4(acc[p], T.W[3][p], n3);
        }
    }
    for (int p = 0; p < 3; ++p) {
        v4d v;
        std::memcpy(&v, xs + 4 * p, sizeof v);
        if (x_prev) std::memcpy(x_prev + 4 * p, &v, sizeof v);
        v += acc[p];
        std::memcpy(xs + 4 * p, &v, sizeof v);
    }
}

// x += the transition's step (Transition) from x, the inputs and, with a cam, its four stage
// moments. The stage moments are taken two at a time (n0 and n1 depend on x alone, n2 and n3 on
// k1 and k2), each lane the scalar Horner sum. x_prev (optional) receives the 12 states before
// the step. One function per cam degree (transition_body<N>), picked once per plant
// (transition_fn()), so a step is one indirect call with no dispatch on the degree. Each is
// built twice: for x86-64-v3 CPUs (AVX2 and FMA: one vfmadd per fused multiply-add) and for the
// baseline (libm's fma); the operations are the same explicit fused multiply-adds in the same
// order, nothing contracted (-ffp-contract=off), so both give the same bits. Only these
// functions are built for FMA: compiling hostsim with -mfma would also switch Eigen's products
// (the loads, the transition's matrices) to FMA and AVX packets and change their rounding
// between machines. HOSTSIM_TRANSITION_TARGET defined (empty): the baseline alone (the test
// that the two builds agree).
using TransitionFn = void (*)(const Transition &, double *, double, double, double, const Cam *, double, double *);
template <int N>
void transition_apply_base(const Transition &T, double *xs, double cmd, double f0, double f1, const Cam *cam, double hh,
                           double *x_prev)
{
    transition_body<N>(T, xs, cmd, f0, f1, cam, hh, x_prev);
}
#if !defined(HOSTSIM_TRANSITION_TARGET) && defined(__x86_64__)
#define HOSTSIM_TRANSITION_V3 1
template <int N>
__attribute__((target("arch=x86-64-v3"))) void transition_apply_v3(const Transition &T, double *xs, double cmd,
                                                                   double f0, double f1, const Cam *cam, double hh,
                                                                   double *x_prev)
{
    transition_body<N>(T, xs, cmd, f0, f1, cam, hh, x_prev);
}
#endif

// The transition step for a cam of n coefficients (0: no cam; as Cam::n) on this CPU: the
// x86-64-v3 build where the CPU has it (the test target_clones("arch=x86-64-v3") makes).
TransitionFn transition_fn(int n)
{
#define HOSTSIM_TRANSITION_TABLE(F)                                                                                    \
    {                                                                                                                  \
        F<0>, F<1>, F<2>, F<3>, F<4>, F<5>, F<6>, F<7>, F<8>, F<-1>                                                    \
    }
    static constexpr TransitionFn base[] = HOSTSIM_TRANSITION_TABLE(transition_apply_base);
    const int i = n >= 0 && n <= 8 ? n : 9;
#ifdef HOSTSIM_TRANSITION_V3
    static constexpr TransitionFn v3[] = HOSTSIM_TRANSITION_TABLE(transition_apply_v3);
    __builtin_cpu_init();
    if (__builtin_cpu_supports("x86-64-v3")) return v3[i];
#endif
#undef HOSTSIM_TRANSITION_TABLE
    return base[i];
}

// uint64 to double as static_cast does, through the signed conversion (one instruction on
// x86-64) below 2^63: every tick and sub-step count here.
inline double u64_to_double(uint64_t v)
{
    return v < (uint64_t{1} << 63) ? static_cast<double>(static_cast<int64_t>(v)) : static_cast<double>(v);
}

// 1, -1 or 0 (0 and NaN), without branches; sgn() is it as a double (+0 for 0)
inline int sgn_class(double v) { return static_cast<int>(v > 0.0) - static_cast<int>(v < 0.0); }
inline double sgn(double v) { return sgn_class(v); }

bool active(uint64_t tick, uint64_t at, uint64_t dur) { return tick >= at && (dur == 0 || tick - at < dur); }

} // namespace

struct plant {
    RigParams rig;
    Aeroelastic aero;
    mutable Loads loads{};           // load_matrices(loads.U); U = NaN: not built yet
    Transition tr{};                 // transition(); U = NaN: not built yet
    TransitionFn tr_apply = nullptr; // transition_fn() of the cam in use (plant_create)
    // fast_tick()'s test that the transition and the loads are built for the one airspeed
    // prof_u[0] and the tick h_tick, kept by every writer of tr.U, tr.h, loads.U and prof_u
    mutable bool tr_current = false;
    uint64_t n_transition = 0;     // sub-steps taken by transition_step() (plant_transition_steps)
    double ms[2][2], ms_inv[2][2]; // plunge/pitch block of M (U-free) and its inverse
    double m_flap[2];              // how beta'' enters the plunge and pitch rows (M column 2)
    double servo_rate, servo_lim;  // rate limit [rad/s], travel [rad]
    double stop_lim[2];            // hard stops [m, rad]
    double stall_pos, stall_neg;   // stall angles [rad]
    double cam[16];                // rig.cam_poly in a fixed array (deriv's inner loop)
    Cam cam_h;                     // the same for the transition (Cam)
    int n_cam = 0;
    plant_config_t cfg;
    double frame_hz = 0.0, h_sub = 0.0; // h_sub: the sub-step in use (integrate())
    uint64_t h_ns = 0;                  // integrate()'s sub-steps per tick, h_ns_step its sub-step
    double h_ns_step = 0.0;
    double fc[2] = {0.0, 0.0}; // Coulomb magnitudes in use [N, N m]
    bool has_fc = false;       // fc[0] > 0 or fc[1] > 0
    bool fc_zero = false;      // fc[0] and fc[1] both +0.0 (no friction: fast_tick()'s own case)
    // No airspeed profile, gust, impulse or hand, and not --rk4-stages: what transition_step()
    // checks per sub-step, known once (update_plain() where one of them is added)
    bool plain = false;
    // plain with one sub-step per tick and a real servo: fast_tick() takes the common tick
    bool fast = false;
    double h_tick = 0.0;            // integrate(1)'s sub-step, 1 / tick_hz
    bool fc_on[2] = {false, false}; // fc[j] > 0
    v2d servo_hit{}, stop_hit{};    // {rate, travel}, {plunge, pitch stop} (+inf without stops)
    double res[2] = {0.0, 0.0};     // encoder resolutions [m, rad]
    bool enc_plain = false;         // no encoder noise, glitch or dropout (update_enc_plain())
    Vec x = Vec::Zero();
    std::vector<double> prof_t{0.0}, prof_u{0.0};
    plant_profile_t prof_mode = PLANT_PROFILE_LINEAR;
    // The command written since the last latch: a flap angle (plant_write_flap_command_rad) or
    // a pulse width (plant_write_servo_pulse_us, or _ns: pending_pulse_ns), converted only where
    // it is latched (pending_rad()), with the arithmetic the conversion had when it ran at every
    // write.
    double pending_cmd_rad = 0.0, pending_pulse_us = 0.0, latched_cmd_rad = 0.0;
    uint32_t pending_pulse_ns = 0;
    enum Pending : uint8_t { kPendingRad, kPendingUs, kPendingNs } pending = kPendingRad;
    uint64_t tick = 0, next_frame = 0;
    double next_frame_t = 0.0; // next_frame / frame_hz (set_next_frame())
    uint64_t latch_tick = 0;   // first_latch_tick(next_frame_t) (set_next_frame())
    Friction fr{{false, false}, {0.0, 0.0}};
    uint32_t flags = 0, latched_flags = 0;
    Pulse gusts[kMaxDisturbances]{}, impulses[kMaxDisturbances]{};
    int n_gusts = 0, n_impulses = 0;
    Hand hands[kMaxDisturbances]{};
    int n_hands = 0;
    double hand_k[2] = {0.0, 0.0}, hand_c[2] = {0.0, 0.0};
    Fault glitches[kMaxFaults]{}, dropouts[kMaxFaults]{};
    int n_glitches = 0, n_dropouts = 0;
    uint16_t enc[2] = {0, 0};
    uint64_t rng = 1;

    plant(const RigParams &r, const plant_config_t &c) : rig(r), aero(r), cfg(c)
    {
        loads.U = std::numeric_limits<double>::quiet_NaN();
        const Eigen::Matrix3d &M = aero.mass();
        const Eigen::Matrix2d Ms = M.topLeftCorner<2, 2>(), Mi = Ms.inverse();
        for (int i = 0; i < 2; ++i) {
            for (int j = 0; j < 2; ++j) {
                ms[i][j] = Ms(i, j);
                ms_inv[i][j] = Mi(i, j);
            }
            m_flap[i] = M(i, 2);
        }
        n_cam = static_cast<int>(std::min<size_t>(rig.cam_poly.size(), 16));
        for (int i = 0; i < n_cam; ++i) cam[i] = rig.cam_poly[i];
        for (int i = 0; i < n_cam; ++i) cam_h.q[i] = rig.cam_k0_nm_per_rad * cam[i];
        if (n_cam == 0) cam_h.q[0] = 0.0;
        cam_h.q[0] -= rig.pitch_stiffness_nm_per_rad;
        cam_h.n = n_cam > 0 ? n_cam : 1;
        for (int i = 0; i < cam_h.n; ++i) cam_h.q2[i] = v2d{cam_h.q[i], cam_h.q[i]};
        // The hand: 20x the rig's own springs, critically damped on each axis alone (a firm
        // grip, not a kinematic clamp: both axes still answer the aerodynamic and inertial
        // coupling, as under a real hand).
        hand_k[0] = 20.0 * rig.plunge_stiffness_n_per_m;
        hand_k[1] = 20.0 * rig.pitch_stiffness_nm_per_rad;
        for (int i = 0; i < 2; ++i) hand_c[i] = 2.0 * std::sqrt(hand_k[i] * ms[i][i]);
        servo_rate = rig.servo_rate_limit_rad_s;
        servo_lim = rig.servo_travel_deg * kDeg;
        stop_lim[0] = rig.plunge_travel_m;
        stop_lim[1] = rig.pitch_travel_deg * kDeg;
        stall_pos = rig.stall_positive_deg * kDeg;
        stall_neg = -rig.stall_negative_deg * kDeg;
    }

    double airspeed(double t) const
    {
        const size_t n = prof_t.size();
        if (t <= prof_t[0] || n == 1) return prof_u[0];
        if (t >= prof_t[n - 1]) return prof_u[n - 1];
        const size_t i = static_cast<size_t>(std::upper_bound(prof_t.begin(), prof_t.end(), t) - prof_t.begin()) - 1;
        if (prof_mode == PLANT_PROFILE_STEPS) return prof_u[i];
        const double f = (t - prof_t[i]) / (prof_t[i + 1] - prof_t[i]);
        return prof_u[i] + f * (prof_u[i + 1] - prof_u[i]);
    }
    double gust_mps(double t) const
    {
        double w = 0.0;
        for (int i = 0; i < n_gusts; ++i) {
            const Pulse &g = gusts[i];
            if (t >= g.t0_s && t <= g.t0_s + g.duration_s)
                w += 0.5 * g.a * (1.0 - std::cos(2.0 * M_PI * (t - g.t0_s) / g.duration_s));
        }
        return w;
    }
    void impulse(double t, double &f, double &m) const
    {
        f = m = 0.0;
        for (int i = 0; i < n_impulses; ++i) {
            const Pulse &p = impulses[i];
            if (t >= p.t0_s && t < p.t0_s + p.duration_s) {
                f += p.a;
                m += p.b;
            }
        }
    }

    void load_matrices(double U) const
    {
        const SecondOrder so = aero.at(U);
        Loads &L = loads;
        for (int i = 0; i < 2; ++i) {
            for (int j = 0; j < 3; ++j) {
                L.K[i][j] = so.K(i, j);
                L.C[i][j] = so.C(i, j);
            }
            for (int j = 0; j < 6; ++j) L.G[i][j] = so.G(i, j);
            L.e[i] = so.e_gust(i);
            L.F[i] = so.F(i);
            L.p[i] = so.p[i];
            L.Ap[i] = so.A[i] * so.p[i];
        }
        for (int j = 0; j < 3; ++j) {
            L.Kc[j] = v2d{L.K[0][j], L.K[1][j]};
            L.Cc[j] = v2d{L.C[0][j], L.C[1][j]};
        }
        for (int j = 0; j < 6; ++j) L.Gc[j] = v2d{L.G[0][j], L.G[1][j]};
        L.ev = v2d{L.e[0], L.e[1]};
        L.Fv = v2d{L.F[0], L.F[1]};
        L.np[0] = v2d{-L.p[0], -L.p[0]};
        L.np[1] = v2d{-L.p[0], -L.p[1]};
        L.np[2] = v2d{-L.p[1], -L.p[1]};
        L.np[3] = v2d{-L.p[0], -L.p[1]};
        L.c0 = so.c0;
        L.F2 = so.F(2);
        L.C22 = so.C(2, 2);
        L.K22 = so.K(2, 2);
        L.U = U;
        note_tr();
    }

    // tr_current from the values it stands for (load_matrices, build_transition, update_plain)
    void note_tr() const
    {
        tr_current = !prof_u.empty() && prof_u[0] == tr.U && h_tick == tr.h && prof_u[0] == loads.U;
    }

    // Right-hand side. `fhold` (optional) receives the friction force on each axis (the holding
    // force for a stuck axis). Plain scalar code over the 14 states: the Eigen 3x3/3x6 products
    // it replaces dominated the runner's profile (same sums, same order of terms).
    void deriv(double t, const double *s, double cmd, const Friction &mode, double *dx, double *fhold) const
    {
        const double U = airspeed(t);
        if (!(U == loads.U)) load_matrices(U);
        const Loads &L = loads;
        const double *q = s, *qd = s + 3, *z = s + 6;
        const double w = n_gusts ? gust_mps(t) : 0.0;
        double g = L.c0 * w; // the gust downwash through C(s) = c0 + sum A_i p_i/(s+p_i)
        for (int i = 0; i < 2; ++i) g += L.Ap[i] * s[12 + i];
        double r[2];
        { // both rows at once: r_i = (((F_i cmd - C_i qd) - K_i q) - G_i z) - e_i g
            const v2d cq = (L.Cc[0] * qd[0] + L.Cc[1] * qd[1]) + L.Cc[2] * qd[2];
            const v2d kq = (L.Kc[0] * q[0] + L.Kc[1] * q[1]) + L.Kc[2] * q[2];
            v2d gz = L.Gc[0] * z[0];
            for (int j = 1; j < 6; ++j) gz += L.Gc[j] * z[j];
            const v2d rv = (((L.Fv * cmd - cq) - kq) - gz) - L.ev * g;
            r[0] = rv[0];
            r[1] = rv[1];
        }
        if (n_impulses) {
            double f_imp, m_imp;
            impulse(t, f_imp, m_imp);
            r[0] += f_imp;
            r[1] += m_imp;
        }
        for (int i = 0; i < n_hands; ++i) {
            const Hand &hd = hands[i];
            if (!hd.gripped || t >= hd.t0_s + hd.ramp_s + hd.hold_s) continue;
            const double ph = hd.ramp_s > 0.0 ? std::min(1.0, (t - hd.t0_s) / hd.ramp_s) : 1.0;
            const double w = 0.5 * (1.0 - std::cos(M_PI * std::max(0.0, ph)));
            for (int j = 0; j < 2; ++j) {
                const double target = hd.grip[j] + w * (hd.goal[j] - hd.grip[j]);
                r[j] += hand_k[j] * (target - q[j]) - hand_c[j] * qd[j];
            }
        }
        if (cfg.nonlinear_cam) {
            const double a = q[1];
            double poly = 0.0, ap = 1.0;
            for (int i = 0; i < n_cam; ++i) {
                poly += cam[i] * ap;
                ap *= a;
            }
            r[1] -= (rig.cam_k0_nm_per_rad * poly - rig.pitch_stiffness_nm_per_rad) * a;
        }
        // Servo row (M row 2 is the unit vector, so it is beta'').
        double bdd = ((L.F2 * cmd - L.C22 * qd[2]) - L.K22 * q[2]);
        if (!cfg.servo_ideal) {
            if ((qd[2] >= servo_rate && bdd > 0.0) || (qd[2] <= -servo_rate && bdd < 0.0)) bdd = 0.0;
            if ((q[2] >= servo_lim && qd[2] >= 0.0 && bdd > 0.0) || (q[2] <= -servo_lim && qd[2] <= 0.0 && bdd < 0.0))
                bdd = 0.0;
        }
        r[0] -= m_flap[0] * bdd;
        r[1] -= m_flap[1] * bdd;
        double f[2] = {0.0, 0.0}, acc[2] = {0.0, 0.0};
        for (int j = 0; j < 2; ++j)
            if (!mode.stuck[j]) f[j] = -fc[j] * mode.dir[j];
        if (mode.stuck[0] && mode.stuck[1]) {
            f[0] = -r[0];
            f[1] = -r[1];
        } else if (mode.stuck[0]) {
            acc[1] = (r[1] + f[1]) / ms[1][1];
            f[0] = ms[0][1] * acc[1] - r[0];
        } else if (mode.stuck[1]) {
            acc[0] = (r[0] + f[0]) / ms[0][0];
            f[1] = ms[1][0] * acc[0] - r[1];
        } else {
            const double v0 = r[0] + f[0], v1 = r[1] + f[1];
            acc[0] = ms_inv[0][0] * v0 + ms_inv[0][1] * v1;
            acc[1] = ms_inv[1][0] * v0 + ms_inv[1][1] * v1;
        }
        if (fhold) {
            fhold[0] = f[0];
            fhold[1] = f[1];
        }
        dx[0] = mode.stuck[0] ? 0.0 : qd[0];
        dx[1] = mode.stuck[1] ? 0.0 : qd[1];
        dx[2] = qd[2];
        dx[3] = acc[0];
        dx[4] = acc[1];
        dx[5] = bdd;
        // dx[6 + 3 i + j] = -p_i z[3 i + j] + q_j, dx[12 + i] = -p_i s[12 + i] + w, in pairs
        const v2d l0 = L.np[0] * v2d{z[0], z[1]} + v2d{q[0], q[1]};
        const v2d l1 = L.np[1] * v2d{z[2], z[3]} + v2d{q[2], q[0]};
        const v2d l2 = L.np[2] * v2d{z[4], z[5]} + v2d{q[1], q[2]};
        const v2d l3 = L.np[3] * v2d{s[12], s[13]} + w;
        dx[6] = l0[0];
        dx[7] = l0[1];
        dx[8] = l1[0];
        dx[9] = l1[1];
        dx[10] = l2[0];
        dx[11] = l2[1];
        dx[12] = l3[0];
        dx[13] = l3[1];
    }

    // Force needed to hold axis j still at state s (other axis in its current mode).
    double holding_force(double t, const Vec &s, double cmd, int j) const
    {
        Friction m = fr;
        m.stuck[j] = true;
        Vec probe = s, dx;
        probe(3 + j) = 0.0;
        double f[2];
        deriv(t, probe.data(), cmd, m, dx.data(), f);
        return f[j];
    }

    double gauss()
    {
        auto next = [this]() {
            uint64_t z = (rng += 0x9E3779B97F4A7C15ull);
            z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
            z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
            z ^= z >> 31;
            return (static_cast<double>(z >> 11) + 0.5) * (1.0 / 9007199254740992.0);
        };
        const double u1 = next(), u2 = next();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
    }

    __attribute__((always_inline)) void sample_encoders()
    {
        if (enc_plain) {
            sample_encoders_plain();
            return;
        }
        sample_encoders_faults();
    }

    // sample_encoders() without noise, glitches or dropouts
    // (sample_encoders_faults() without its noise, glitch and dropout terms: both divisions in
    // one vector, each lane the scalar quotient; |v| <= 9e15 is its finite-and-in-range test)
    // Where both |v| < 2^31 - 1 (every count a rig reads), the two roundings and conversions in
    // one vector each: the same sum per lane, and the int32 conversion truncates it to the value
    // the int64 one gives.
    void sample_encoders_plain()
    {
        const v2d v = v2d{x(0), x(1)} / v2d{res[0], res[1]};
        const v2d av = reinterpret_cast<v2d>(reinterpret_cast<v2l>(v) & kAbsMask);
        if (all_lanes(reinterpret_cast<v2l>(av < v2d{2147483647.0, 2147483647.0}))) {
            const v2l half = reinterpret_cast<v2l>(v2d{0.49999999999999994, 0.49999999999999994});
            const v2d r = v + reinterpret_cast<v2d>(half | (reinterpret_cast<v2l>(v) & ~kAbsMask)); // v + copysign
            const v2i raw = __builtin_convertvector(r, v2i);
            enc[0] = static_cast<uint16_t>(static_cast<uint32_t>(raw[0]));
            enc[1] = static_cast<uint16_t>(static_cast<uint32_t>(raw[1]));
            return;
        }
        for (int j = 0; j < 2; ++j) {
            if (!(std::fabs(v[j]) <= 9.0e15)) continue;
            const long long raw = static_cast<long long>(v[j] + std::copysign(0.49999999999999994, v[j]));
            enc[j] = static_cast<uint16_t>(static_cast<unsigned long long>(raw));
        }
    }

    __attribute__((noinline)) void sample_encoders_faults()
    {
        for (int j = 0; j < 2; ++j) {
            double v = x(j) / res[j];
            if (cfg.encoder_noise_counts[j] > 0.0) v += cfg.encoder_noise_counts[j] * gauss();
            if (!std::isfinite(v) || std::fabs(v) > 9.0e15) continue;
            // llround(v) (half away from zero) without the libm call: exact for |v| < 2^53 (the
            // sum rounds to the integer llround gives or to one below a .5 that truncates right)
            long long raw = static_cast<long long>(v + std::copysign(0.49999999999999994, v));
            for (int i = 0; i < n_glitches; ++i)
                if (glitches[i].channel == j && active(tick, glitches[i].at_tick, glitches[i].duration_ticks))
                    raw += glitches[i].jump_counts;
            bool frozen = false;
            for (int i = 0; i < n_dropouts; ++i)
                frozen = frozen ||
                    (dropouts[i].channel == j && active(tick, dropouts[i].at_tick, dropouts[i].duration_ticks));
            if (!frozen) enc[j] = static_cast<uint16_t>(static_cast<unsigned long long>(raw));
        }
    }

    double pending_rad() const
    {
        if (pending == kPendingRad) return pending_cmd_rad;
        const double us = pending == kPendingNs ? pending_pulse_ns / 1000.0 : pending_pulse_us;
        const double deg = (us - rig.pulse_neutral_us) / rig.pulse_us_per_deg;
        return deg * kDeg;
    }

    void set_next_frame(uint64_t k)
    {
        next_frame = k;
        next_frame_t = static_cast<double>(k) / frame_hz;
        latch_tick = first_latch_tick(next_frame_t);
    }

    // The first tick n at which fast_tick()'s latch_frames() latches edge time tf: its test
    // tf <= n h_tick + 1e-6 h_tick (with t and h_sub as fast_tick() sets them) is monotone in n,
    // so it fails at every earlier tick and fast_tick() calls latch_frames() from n on only.
    uint64_t first_latch_tick(double tf) const
    {
        const double hh = h_tick;
        auto latches = [&](uint64_t n) { return tf <= u64_to_double(n) * hh + 1e-6 * hh; };
        const double est = tf / hh;
        if (!(est > 0.0)) return 0; // (tf <= 0: every tick)
        if (!(est < 4.0e18)) return UINT64_MAX;
        uint64_t n = static_cast<uint64_t>(est); // (a start near the answer)
        while (n > 0 && latches(n - 1)) --n;
        while (!latches(n)) ++n;
        return n;
    }

    void latch_frames(double t)
    {
        // Edge k at k / frame_hz; tolerance of a millionth of a sub-step against rounding.
        while (next_frame_t <= t + 1e-6 * h_sub) {
            double deg = pending_rad() / kDeg;
            const double lim = rig.servo_travel_deg;
            if (deg > lim || deg < -lim) {
                deg = std::clamp(deg, -lim, lim);
                flags |= PLANT_FLAG_SERVO_TRAVEL;
            }
            if (rig.servo_resolution_deg > 0.0)
                deg = std::round(deg / rig.servo_resolution_deg) * rig.servo_resolution_deg;
            latched_cmd_rad = deg * kDeg;
            set_next_frame(next_frame + 1);
        }
    }

    void decide_friction(double t, double cmd)
    {
        for (int j = 0; j < 2; ++j) {
            if (fc[j] <= 0.0) {
                fr.stuck[j] = false;
                fr.dir[j] = sgn(x(3 + j));
                continue;
            }
            const double v = x(3 + j);
            if (fr.stuck[j] || v == 0.0) {
                const double fh = holding_force(t, x, cmd, j);
                if (std::fabs(fh) <= fc[j]) {
                    fr.stuck[j] = true;
                    x(3 + j) = 0.0;
                } else {
                    fr.stuck[j] = false;
                    fr.dir[j] = -sgn(fh);
                }
            } else {
                fr.dir[j] = sgn(v);
            }
        }
    }

    void after_substep(double t, double cmd)
    {
        // Stick when the sliding velocity reached or crossed zero and friction can hold.
        for (int j = 0; j < (has_fc ? 2 : 0); ++j) {
            if (fc[j] <= 0.0 || fr.stuck[j]) continue;
            const double v = x(3 + j);
            if (sgn(v) != fr.dir[j]) {
                const double fh = holding_force(t, x, cmd, j);
                if (std::fabs(fh) <= fc[j]) {
                    fr.stuck[j] = true;
                    x(3 + j) = 0.0;
                }
            }
        }
        limits_and_flags();
    }

    // after_substep() past the friction: the servo's rate and travel, the stops, the flags.
    void limits_and_flags()
    {
        if (!cfg.servo_ideal) {
            const double R = servo_rate, lim = servo_lim;
            if (std::fabs(x(5)) >= R) {
                x(5) = std::clamp(x(5), -R, R);
                flags |= PLANT_FLAG_SERVO_RATE;
            }
            if (std::fabs(x(2)) >= lim) {
                x(2) = std::clamp(x(2), -lim, lim);
                if (x(2) * x(5) > 0.0) x(5) = 0.0;
                flags |= PLANT_FLAG_SERVO_TRAVEL;
            }
        }
        if (cfg.hard_stops) {
            const double *lim = stop_lim;
            const uint32_t bit[2] = {PLANT_FLAG_STOP_PLUNGE, PLANT_FLAG_STOP_PITCH};
            for (int j = 0; j < 2; ++j) {
                if (std::fabs(x(j)) >= lim[j]) {
                    x(j) = std::clamp(x(j), -lim[j], lim[j]);
                    if (x(j) * x(3 + j) > 0.0) x(3 + j) = 0.0;
                    flags |= bit[j];
                }
            }
        }
        if (x(1) > stall_pos || x(1) < stall_neg) flags |= PLANT_FLAG_STALL;
        if (fr.stuck[0]) flags |= PLANT_FLAG_STICK_PLUNGE;
        if (fr.stuck[1]) flags |= PLANT_FLAG_STICK_PITCH;
    }

    // True when no RK4 stage of the servo over [t, t + hh] can reach its rate or travel limit:
    // each stage's beta' is beta' + c h beta''_prev (c <= 1) and beta'' is bounded by
    // |F2 cmd| + C22 |beta'| + K22 |beta|, so every stage's |beta'| is at most the fixed point
    // V = (|beta'| + h (|F2 cmd| + K22 |beta|)) / (1 - h C22 - h^2 K22) and its |beta| at most
    // |beta| + h V (a margin of 1e-9 covers the rounding of the stage values). Then deriv() cuts
    // nothing, without forming the four stages.
    bool servo_inside(double b, double bd, double cmd, double hh) const
    {
        const Loads &L = loads;
        const double v = (std::fabs(bd) + hh * (std::fabs(L.F2 * cmd) + L.K22 * std::fabs(b))) * tr.servo_inv;
        // V (1 + 1e-9) < rate and (|beta| + h V) (1 + 1e-9) < travel in one comparison
        // (servo_hit = {rate, travel})
        const v2d w = v2d{v, std::fabs(b) + hh * v} * v2d{1.0 + 1e-9, 1.0 + 1e-9};
        return all_lanes(reinterpret_cast<v2l>(w < servo_hit));
    }

    // The servo's limits as deriv() applies them: true where beta'' would be cut at this stage.
    bool servo_cut(double b, double bd, double bdd) const
    {
        return (bd >= servo_rate && bdd > 0.0) || (bd <= -servo_rate && bdd < 0.0) ||
            (b >= servo_lim && bd >= 0.0 && bdd > 0.0) || (b <= -servo_lim && bd <= 0.0 && bdd < 0.0);
    }

    // Transition for airspeed U and step hh (see Transition): A of the affine right-hand side of
    // deriv() with both axes sliding and the servo inside its limits, from the same load rows.
    void build_transition(double U, double hh)
    {
        using M12 = Eigen::Matrix<double, 12, 12>;
        using V12 = Eigen::Matrix<double, 12, 1>;
        if (!(U == loads.U)) load_matrices(U);
        const Loads &L = loads;
        M12 A = M12::Zero();
        V12 bc = V12::Zero(), e0 = V12::Zero(), e1 = V12::Zero();
        for (int j = 0; j < 3; ++j) A(j, 3 + j) = 1.0;
        // servo row: beta'' = F2 cmd - C22 beta' - K22 beta
        A(5, 2) = -L.K22;
        A(5, 5) = -L.C22;
        bc(5) = L.F2;
        // rows 0, 1 of the loads, with beta'' substituted (r_j -= m_flap_j beta''), through M_s^-1
        double rq[2][12] = {}, rc[2];
        for (int j = 0; j < 2; ++j) {
            for (int k = 0; k < 3; ++k) {
                rq[j][k] = -L.K[j][k];
                rq[j][3 + k] = -L.C[j][k];
            }
            for (int k = 0; k < 6; ++k) rq[j][6 + k] = -L.G[j][k];
            rq[j][2] += m_flap[j] * L.K22;
            rq[j][5] += m_flap[j] * L.C22;
            rc[j] = L.F[j] - m_flap[j] * L.F2;
        }
        for (int i = 0; i < 2; ++i) {
            for (int k = 0; k < 12; ++k) A(3 + i, k) = ms_inv[i][0] * rq[0][k] + ms_inv[i][1] * rq[1][k];
            bc(3 + i) = ms_inv[i][0] * rc[0] + ms_inv[i][1] * rc[1];
            e0(3 + i) = ms_inv[i][0];
            e1(3 + i) = ms_inv[i][1];
        }
        // lag states: z_{3i+j}' = -p_i z_{3i+j} + q_j
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 3; ++j) {
                A(6 + 3 * i + j, 6 + 3 * i + j) = -L.p[i];
                A(6 + 3 * i + j, j) = 1.0;
            }
        const M12 I = M12::Identity(), Ah = hh * A, Ah2 = Ah * Ah, Ah3 = Ah2 * Ah, Ah4 = Ah3 * Ah;
        const M12 D = Ah + Ah2 / 2.0 + Ah3 / 6.0 + Ah4 / 24.0;
        const M12 G = hh * (I + Ah / 2.0 + Ah2 / 6.0 + Ah3 / 24.0);
        const M12 W[4] = {hh / 6.0 * (I + Ah + Ah2 / 2.0 + Ah3 / 4.0), hh / 6.0 * (2.0 * I + Ah + Ah2 / 2.0),
                          hh / 6.0 * (2.0 * I + Ah), hh / 6.0 * I};
        // n enters like the pitch Coulomb force (column e1); rows 12, 13: A and A^2 row 4
        const M12 A2 = A * A;
        auto col = [&](const V12 &top, double r12, double r13, v4d out[4]) {
            double v[16] = {};
            for (int i = 0; i < 12; ++i) v[i] = top(i);
            v[12] = r12;
            v[13] = r13;
            for (int p = 0; p < 4; ++p) out[p] = v4d{v[4 * p], v[4 * p + 1], v[4 * p + 2], v[4 * p + 3]};
        };
        for (int j = 0; j < 12; ++j) col(D.col(j), A(4, j), A2(4, j), tr.D[j]);
        col(G * bc, bc(4), A.row(4).dot(bc), tr.Gc);
        col(G * e0, e0(4), A.row(4).dot(e0), tr.G0);
        col(G * e1, e1(4), A.row(4).dot(e1), tr.G1);
        for (int i = 0; i < 4; ++i) {
            v4d w[4];
            col(W[i] * e1, 0.0, 0.0, w);
            for (int p = 0; p < 3; ++p) tr.W[i][p] = w[p];
        }
        tr.e4 = e1(4);
        tr.aw4 = A.row(4).dot(e1);
        const double den = 1.0 - hh * L.C22 - hh * hh * L.K22;
        tr.servo_inv = den > 0.0 ? 1.0 / den : std::numeric_limits<double>::infinity();
        tr.U = U;
        tr.h = hh;
        note_tr();
    }

    // sample_encoders() may take its plain path: no noise, glitch or dropout configured
    void update_enc_plain()
    {
        enc_plain = !(cfg.encoder_noise_counts[0] > 0.0) && !(cfg.encoder_noise_counts[1] > 0.0) && n_glitches == 0 &&
            n_dropouts == 0;
    }

    void update_plain()
    {
        plain = !cfg.rk4_stages && n_gusts == 0 && prof_t.size() == 1 && n_impulses == 0 && n_hands == 0;
        fast = plain && cfg.substeps == 1 && !cfg.servo_ideal;
        note_tr();
    }

    // One RK4 sub-step [t, t + hh] by the transition when it applies (see Transition); false
    // (nothing changed) where it does not, and the caller takes deriv()'s four stages.
    bool transition_step(double t, double hh, double cmd)
    {
        if (fr.stuck[0] || fr.stuck[1]) return false;
        const double U = plain ? prof_u[0] : airspeed(t); // (airspeed() of a one-point profile)
        if (!plain) {
            if (cfg.rk4_stages || n_gusts) return false;
            const double te = t + hh;
            if (prof_t.size() > 1 && !(airspeed(t + 0.5 * hh) == U && airspeed(te) == U)) return false;
            for (int i = 0; i < n_impulses; ++i)
                if (!(te < impulses[i].t0_s || t >= impulses[i].t0_s + impulses[i].duration_s)) return false;
            for (int i = 0; i < n_hands; ++i)
                if (hands[i].gripped && t < hands[i].t0_s + hands[i].ramp_s + hands[i].hold_s) return false;
        }
        double *xs = x.data();
        if (!(U == tr.U && hh == tr.h)) build_transition(U, hh);
        if (!(U == loads.U)) load_matrices(U);
        if (!servo_uncut(xs[2], xs[5], cmd, hh)) return false;
        tr_apply(tr, xs, cmd, -fc[0] * fr.dir[0], -fc[1] * fr.dir[1], &cam_h, hh, nullptr);
        ++n_transition;
        return true;
    }

    // True where deriv() cuts the servo's beta'' at no RK4 stage of [t, t + hh] (always with an
    // ideal servo): the bound servo_inside(), else the four stages as RK4 forms them (deriv()
    // cuts beta'' only at or beyond the rate or travel limit).
    bool servo_uncut(double b, double bd, double cmd, double hh) const
    {
        if (cfg.servo_ideal || servo_inside(b, bd, cmd, hh)) return true;
        const Loads &L = loads;
        const double h2 = 0.5 * hh, fc2 = L.F2 * cmd;
        const double d1 = (fc2 - L.C22 * bd) - L.K22 * b;
        const double b2 = b + h2 * bd, bd2 = bd + h2 * d1;
        const double d2 = (fc2 - L.C22 * bd2) - L.K22 * b2;
        const double b3 = b + h2 * bd2, bd3 = bd + h2 * d2;
        const double d3 = (fc2 - L.C22 * bd3) - L.K22 * b3;
        const double b4 = b + hh * bd3, bd4 = bd + hh * d3;
        const double d4 = (fc2 - L.C22 * bd4) - L.K22 * b4;
        return !(servo_cut(b, bd, d1) || servo_cut(b2, bd2, d2) || servo_cut(b3, bd3, d3) || servo_cut(b4, bd4, d4));
    }

    // step()'s tick in its common case, the same operations in the same order without the
    // general path's bookkeeping: one sub-step (`fast`: plain, substeps 1, a real servo), no
    // axis stuck, each axis with Coulomb friction sliding with a nonzero velocity (then
    // decide_friction() keeps it sliding in its direction), the transition built, the servo
    // uncut, and no friction axis whose velocity changes sign or reaches zero over the tick
    // (after_substep()'s stick test and friction_event() then find nothing). Where one of
    // these fails it restores what it changed and returns false, and step() takes the tick its
    // general way from the start (a friction event there redoes it in finer sub-steps).
    bool fast_tick()
    {
        const double hh = h_tick;
        uint16_t stuck; // both stuck flags in one test
        std::memcpy(&stuck, fr.stuck, sizeof stuck);
        if (stuck || !tr_current) return false; // (U == tr.U && hh == tr.h && U == loads.U)
        const double v0 = x(3), v1 = x(4);
        if (has_fc && ((fc_on[0] && v0 == 0.0) || (fc_on[1] && v1 == 0.0))) return false;
        flags = 0;
        // the latch's state before it, kept where this tick latches (latch_frames() latches
        // nothing before latch_tick), for a tick that falls back to step()'s general path
        const bool latching = tick >= latch_tick;
        double latched0 = 0.0;
        uint64_t frame0 = 0;
        if (latching) {
            latched0 = latched_cmd_rad;
            frame0 = next_frame;
            h_sub = hh;
            latch_frames(u64_to_double(tick) * hh);
        }
        const double cmd = latched_cmd_rad;
        double *xs = x.data();
        if (!servo_uncut(xs[2], xs[5], cmd, hh)) {
            if (latching) {
                latched_cmd_rad = latched0;
                set_next_frame(frame0);
            }
            return false;
        }
        const v2d v = {v0, v1};
        v2d dir0 = {0.0, 0.0}, d = {0.0, 0.0}, f;
        if (!fc_zero) {
            dir0 = v2d{fr.dir[0], fr.dir[1]}; // (the stuck flags: both false, left as they are)
            // sgn(v) of both axes at once: 1.0 where v > 0, -1.0 where v < 0, +0.0 for 0 and NaN
            const v2d one = {1.0, 1.0};
            d = (v2d)((v2l)(v > 0.0) & (v2l)one) - (v2d)((v2l)(v < 0.0) & (v2l)one);
            fr.dir[0] = d[0];
            fr.dir[1] = d[1];
            f = -v2d{fc[0], fc[1]} * d;
        } else {
            // fc = +0: f = -0.0 sgn(v) is -0.0 where sgn(v) is 1 or +0 (v = 0, NaN) and +0.0
            // where v < 0: the sign bit where v < 0 fails. fr.dir is left as it is: without
            // friction it is read only after decide_friction() sets it (holding_force() and
            // friction_event() run only with friction, and no event below restores it).
            f = reinterpret_cast<v2d>(~reinterpret_cast<v2l>(v < 0.0) & v2l{INT64_MIN, INT64_MIN});
        }
        const double d0 = d[0], d1 = d[1];
        double x0[12];
        tr_apply(tr, xs, cmd, f[0], f[1], &cam_h, hh, x0);
        // a friction axis whose sign changed: after_substep() may stick it; an event either way
        // (its velocity was nonzero, d = +-1: v d > 0 exactly where sgn(v) is still d)
        bool event = has_fc && ((fc_on[0] && !(xs[3] * d0 > 0.0)) || (fc_on[1] && !(xs[4] * d1 > 0.0)));
        if (!event) {
            // limits_and_flags() changes something only where one of these is at its limit
            // (stop_hit: the stops, +inf without them); else only the stall flag can be set
            if (any_abs_ge(v2d{xs[5], xs[2]}, servo_hit, v2d{xs[0], xs[1]}, stop_hit)) {
                limits_and_flags();
                event = has_fc && ((fc_on[0] && !(xs[3] * d0 > 0.0)) || (fc_on[1] && !(xs[4] * d1 > 0.0)));
            } else if (xs[1] > stall_pos || xs[1] < stall_neg) {
                flags |= PLANT_FLAG_STALL;
            }
        }
        if (event) {
            std::memcpy(xs, x0, sizeof x0);
            fr.dir[0] = dir0[0];
            fr.dir[1] = dir0[1];
            if (latching) {
                latched_cmd_rad = latched0;
                set_next_frame(frame0);
            }
            return false;
        }
        ++n_transition;
        return true;
    }

    // One tick in `ns` RK4 sub-steps of h = 1 / (tick_hz ns).
    void integrate(uint64_t ns)
    {
        if (ns != h_ns) {
            h_ns = ns;
            h_ns_step = 1.0 / (cfg.tick_hz * static_cast<double>(ns));
        }
        const double hh = h_ns_step;
        h_sub = hh;
        for (uint64_t n = 0; n < ns; ++n) {
            const double t = u64_to_double(tick * ns + n) * hh;
            double cmd;
            if (cfg.servo_ideal) {
                cmd = latched_cmd_rad = pending_rad();
            } else {
                latch_frames(t);
                cmd = latched_cmd_rad;
            }
            decide_friction(t, cmd);
            if (transition_step(t, hh, cmd)) {
                after_substep(t + hh, cmd);
                continue;
            }
            // RK4 over the 14 states (same arithmetic as the Eigen expressions it replaces:
            // x + (h/2) k1, ..., x + h/6 (((k1 + 2 k2) + 2 k3) + k4)).
            double *xs = x.data();
            double k1[14], k2[14], k3[14], k4[14], xt[14];
            const double h2 = 0.5 * hh, h6 = hh / 6.0;
            deriv(t, xs, cmd, fr, k1, nullptr);
            for (int i = 0; i < 14; ++i) xt[i] = xs[i] + h2 * k1[i];
            deriv(t + 0.5 * hh, xt, cmd, fr, k2, nullptr);
            for (int i = 0; i < 14; ++i) xt[i] = xs[i] + h2 * k2[i];
            deriv(t + 0.5 * hh, xt, cmd, fr, k3, nullptr);
            for (int i = 0; i < 14; ++i) xt[i] = xs[i] + hh * k3[i];
            deriv(t + hh, xt, cmd, fr, k4, nullptr);
            for (int i = 0; i < 14; ++i) xs[i] = xs[i] + h6 * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]);
            after_substep(t + hh, cmd);
        }
    }

    // A friction event in this tick: an axis with Coulomb friction reversed, stuck or broke
    // away (its sliding direction or stuck state differs from the tick's start).
    bool friction_event(const Vec &x0, const Friction &f0) const
    {
        for (int j = 0; j < 2; ++j)
            if (fc[j] > 0.0 && (fr.stuck[j] != f0.stuck[j] || sgn(x(3 + j)) != sgn(x0(3 + j)))) return true;
        return false;
    }

    // Sub-steps of a tick that holds a friction event: the default is one RK4 step
    // per tick (4 before), accurate to ~1e-9 m on smooth motion, but the Coulomb force's sign
    // is frozen over a sub-step, so a reversal is only resolved to a sub-step. Such a tick is
    // redone from its start with `substeps * kFrictionRefine` sub-steps, the resolution the
    // friction tests were written for, at the cost of a few ticks per reversal.
    static constexpr uint64_t kFrictionRefine = 4;

    void step()
    {
        if (fast && fast_tick()) {
            ++tick;
            latched_flags |= flags;
            sample_encoders();
            return;
        }
        flags = 0;
        const uint64_t ns = static_cast<uint64_t>(cfg.substeps);
        for (int i = 0; i < n_hands; ++i) {
            const double t_tick = u64_to_double(tick) / cfg.tick_hz;
            if (!hands[i].gripped && t_tick >= hands[i].t0_s) {
                hands[i].gripped = true;
                hands[i].grip[0] = x(0);
                hands[i].grip[1] = x(1);
            }
        }
        if (has_fc) {
            const Vec x0 = x;
            const Friction f0 = fr;
            const double latched0 = latched_cmd_rad;
            const uint64_t frame0 = next_frame;
            integrate(ns);
            if (friction_event(x0, f0)) {
                x = x0;
                fr = f0;
                latched_cmd_rad = latched0;
                set_next_frame(frame0);
                flags = 0;
                integrate(ns * kFrictionRefine);
            }
        } else {
            integrate(ns);
        }
        ++tick;
        latched_flags |= flags;
        sample_encoders();
    }
};

namespace
{

void set_err(char *errbuf, size_t errlen, const std::string &msg)
{
    if (errbuf != nullptr && errlen > 0) std::snprintf(errbuf, errlen, "%s", msg.c_str());
}

bool is_finite(double v) { return std::isfinite(v); }

} // namespace

extern "C" {

plant_config_t plant_config_default(void)
{
    plant_config_t c;
    std::memset(&c, 0, sizeof c);
    c.tick_hz = 1000.0;
    c.substeps = 1;
    c.pwm_frame_hz = 0.0;
    c.servo_ideal = 0;
    c.nonlinear_cam = 0;
    c.friction = 1;
    c.hard_stops = 1;
    c.encoder_noise_counts[0] = c.encoder_noise_counts[1] = 0.0;
    c.noise_seed = 1;
    c.rk4_stages = 0;
    return c;
}

int plant_create(const char *model_path, const plant_config_t *config, plant_t **out, char *errbuf, size_t errlen)
{
    if (out == nullptr) {
        set_err(errbuf, errlen, "plant_create: out is NULL");
        return PLANT_ERR_ARG;
    }
    *out = nullptr;
    if (model_path == nullptr || config == nullptr) {
        set_err(errbuf, errlen, "plant_create: model_path and config are required");
        return PLANT_ERR_ARG;
    }
    const plant_config_t &c = *config;
    if (!is_finite(c.tick_hz) || c.tick_hz <= 0.0) {
        set_err(errbuf, errlen, "config tick_hz: must be a positive number");
        return PLANT_ERR_CONFIG;
    }
    if (c.substeps < 1 || c.substeps > 1000) {
        set_err(errbuf, errlen, "config substeps: must be 1..1000");
        return PLANT_ERR_CONFIG;
    }
    for (int j = 0; j < PLANT_ENC_COUNT; ++j) {
        if (!is_finite(c.encoder_noise_counts[j]) || c.encoder_noise_counts[j] < 0.0) {
            set_err(errbuf, errlen, "config encoder_noise_counts: must be >= 0");
            return PLANT_ERR_CONFIG;
        }
    }
    try {
        RigParams rig;
        std::string err;
        if (!hostsim::load_rig_model(model_path, rig, err)) {
            set_err(errbuf, errlen, err);
            return PLANT_ERR_MODEL;
        }
        const double frame_hz = c.pwm_frame_hz == 0.0 ? rig.servo_pwm_frame_hz : c.pwm_frame_hz;
        if (!is_finite(frame_hz) || frame_hz < 50.0 || frame_hz > 333.0) {
            set_err(errbuf, errlen,
                    c.pwm_frame_hz == 0.0
                        ? "model file '" + std::string(model_path) + "': key [servo] pwm_frame_hz: must be in 50..333"
                        : std::string("config pwm_frame_hz: must be 0 (model file) or 50..333"));
            return c.pwm_frame_hz == 0.0 ? PLANT_ERR_MODEL : PLANT_ERR_CONFIG;
        }
        plant *p = new plant(rig, c);
        p->frame_hz = frame_hz;
        p->h_sub = 1.0 / (c.tick_hz * c.substeps);
        p->h_tick = 1.0 / (c.tick_hz * static_cast<double>(uint64_t{1}));
        p->fc[0] = c.friction ? rig.plunge_coulomb_n : 0.0;
        p->fc[1] = c.friction ? rig.pitch_coulomb_nm : 0.0;
        p->has_fc = p->fc[0] > 0.0 || p->fc[1] > 0.0;
        p->fc_zero = p->fc[0] == 0.0 && p->fc[1] == 0.0 && !std::signbit(p->fc[0]) && !std::signbit(p->fc[1]);
        p->fc_on[0] = p->fc[0] > 0.0;
        p->fc_on[1] = p->fc[1] > 0.0;
        p->servo_hit = v2d{p->servo_rate, p->servo_lim};
        p->stop_hit = c.hard_stops ? v2d{p->stop_lim[0], p->stop_lim[1]} : v2d{INFINITY, INFINITY};
        p->update_plain();
        p->tr_apply = transition_fn(c.nonlinear_cam ? p->cam_h.n : 0);
        p->res[0] = rig.plunge_m_per_count;
        p->res[1] = 2.0 * M_PI / rig.pitch_counts_per_rev;
        p->rng = c.noise_seed;
        p->update_enc_plain();
        p->sample_encoders();
        *out = p;
        return PLANT_OK;
    } catch (const std::bad_alloc &) {
        set_err(errbuf, errlen, "plant_create: out of memory");
        return PLANT_ERR_NOMEM;
    } catch (const std::exception &e) {
        set_err(errbuf, errlen, std::string("plant_create: ") + e.what());
        return PLANT_ERR_MODEL;
    }
}

void plant_destroy(plant_t *plant) { delete plant; }

int plant_set_airspeed_profile(plant_t *p, const double *t_s, const double *u_mps, size_t n, plant_profile_t mode)
{
    if (p == nullptr || t_s == nullptr || u_mps == nullptr || n == 0 ||
        (mode != PLANT_PROFILE_LINEAR && mode != PLANT_PROFILE_STEPS))
        return PLANT_ERR_ARG;
    for (size_t i = 0; i < n; ++i) {
        if (!is_finite(t_s[i]) || !is_finite(u_mps[i]) || u_mps[i] < 0.0) return PLANT_ERR_ARG;
        if (i > 0 && !(t_s[i] > t_s[i - 1])) return PLANT_ERR_ARG;
    }
    try {
        p->prof_t.assign(t_s, t_s + n);
        p->prof_u.assign(u_mps, u_mps + n);
    } catch (const std::bad_alloc &) {
        p->update_plain(); // (prof_t may have changed)
        return PLANT_ERR_NOMEM;
    }
    p->prof_mode = mode;
    p->update_plain();
    return PLANT_OK;
}

int plant_set_initial_state(plant_t *p, const double x[PLANT_N_STATES])
{
    if (p == nullptr || x == nullptr) return PLANT_ERR_ARG;
    for (int i = 0; i < PLANT_N_STATES; ++i)
        if (!is_finite(x[i])) return PLANT_ERR_ARG;
    for (int i = 0; i < PLANT_N_STATES; ++i) p->x(i) = x[i];
    p->x(12) = p->x(13) = 0.0;
    p->fr = Friction{{false, false}, {0.0, 0.0}};
    p->sample_encoders();
    return PLANT_OK;
}

int plant_hand_preroll(plant_t *p, long k, long preroll_ticks, double tick_hz, double ic_h_m, double ic_alpha_rad)
{
    if (p == nullptr || !(tick_hz > 0.0)) return PLANT_ERR_ARG;
    // the hand holds through the release tick k = preroll_ticks (the wing is at rest there: t = 0)
    if (k > preroll_ticks || (ic_h_m == 0.0 && ic_alpha_rad == 0.0)) return PLANT_OK;
    const double pi = 3.14159265358979323846;
    const long hold_ticks = std::lround(0.8 * static_cast<double>(preroll_ticks));
    double w = 1.0, wd = 0.0;
    if (hold_ticks > 0 && k < hold_ticks) {
        w = 0.5 * (1.0 - std::cos(pi * static_cast<double>(k) / static_cast<double>(hold_ticks)));
        wd = 0.5 * pi / (static_cast<double>(hold_ticks) / tick_hz) *
            std::sin(pi * static_cast<double>(k) / static_cast<double>(hold_ticks));
    }
    double x[PLANT_N_STATES] = {0};
    x[0] = w * ic_h_m;
    x[1] = w * ic_alpha_rad;
    x[2] = p->x(2); /* the servo is not the hand's */
    x[3] = wd * ic_h_m;
    x[4] = wd * ic_alpha_rad;
    x[5] = p->x(5);
    // steady flow around the held wing: each lag state at its equilibrium q_j / p_i (they were
    // zeroed every tick), at the plant's airspeed now
    // (the lag poles of aero.at(U), from the plant's cache of them)
    const double U = p->airspeed(static_cast<double>(p->tick) / p->cfg.tick_hz);
    if (!(U == p->loads.U)) p->load_matrices(U);
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 3; ++j) x[6 + 3 * i + j] = p->loads.p[i] > 0.0 ? x[j] / p->loads.p[i] : 0.0;
    return plant_set_initial_state(p, x);
}

int plant_write_flap_command_rad(plant_t *p, double beta_com_rad)
{
    if (p == nullptr || !is_finite(beta_com_rad)) return PLANT_ERR_ARG;
    p->pending_cmd_rad = beta_com_rad;
    p->pending = plant::kPendingRad;
    return PLANT_OK;
}

int plant_write_servo_pulse_us(plant_t *p, double pulse_us)
{
    if (p == nullptr || !is_finite(pulse_us)) return PLANT_ERR_ARG;
    p->pending_pulse_us = pulse_us;
    p->pending = plant::kPendingUs;
    return PLANT_OK;
}

int plant_write_servo_pulse_ns(plant_t *p, uint32_t pulse_ns)
{
    if (p == nullptr) return PLANT_ERR_ARG;
    p->pending_pulse_ns = pulse_ns;
    p->pending = plant::kPendingNs;
    return PLANT_OK;
}

int plant_step(plant_t *p)
{
    if (p == nullptr) return PLANT_ERR_ARG;
    p->step();
    return PLANT_OK;
}

void plant_read_encoders(const plant_t *p, uint16_t counts[PLANT_ENC_COUNT])
{
    if (p == nullptr || counts == nullptr) return;
    counts[0] = p->enc[0];
    counts[1] = p->enc[1];
}

void plant_get_state(const plant_t *p, double x[PLANT_N_STATES])
{
    if (p == nullptr || x == nullptr) return;
    std::memcpy(x, p->x.data(), sizeof(double) * PLANT_N_STATES);
}

void plant_get_state_head(const plant_t *p, double *x, int n)
{
    if (p == nullptr || x == nullptr || n <= 0) return;
    std::memcpy(x, p->x.data(), sizeof(double) * static_cast<size_t>(n < PLANT_N_STATES ? n : PLANT_N_STATES));
}

double plant_servo_command_rad(const plant_t *p) { return p ? p->latched_cmd_rad : 0.0; }
double plant_airspeed_mps(const plant_t *p)
{
    return p ? p->airspeed(static_cast<double>(p->tick) / p->cfg.tick_hz) : 0.0;
}
double plant_time_s(const plant_t *p) { return p ? static_cast<double>(p->tick) / p->cfg.tick_hz : 0.0; }
uint64_t plant_tick(const plant_t *p) { return p ? p->tick : 0; }
uint64_t plant_transition_steps(const plant_t *p) { return p ? p->n_transition : 0; }
uint32_t plant_get_flags(const plant_t *p) { return p ? p->flags : 0; }
uint32_t plant_get_latched_flags(const plant_t *p) { return p ? p->latched_flags : 0; }

int plant_add_gust(plant_t *p, double t0_s, double duration_s, double peak_mps)
{
    if (p == nullptr || !is_finite(t0_s) || !is_finite(duration_s) || duration_s <= 0.0 || !is_finite(peak_mps))
        return PLANT_ERR_ARG;
    if (p->n_gusts >= kMaxDisturbances) return PLANT_ERR_FULL;
    p->gusts[p->n_gusts++] = Pulse{t0_s, duration_s, peak_mps, 0.0};
    p->update_plain();
    return PLANT_OK;
}

int plant_add_impulse(plant_t *p, double t0_s, double duration_s, double force_n, double moment_nm)
{
    if (p == nullptr || !is_finite(t0_s) || !is_finite(duration_s) || duration_s <= 0.0 || !is_finite(force_n) ||
        !is_finite(moment_nm))
        return PLANT_ERR_ARG;
    if (p->n_impulses >= kMaxDisturbances) return PLANT_ERR_FULL;
    p->impulses[p->n_impulses++] = Pulse{t0_s, duration_s, force_n, moment_nm};
    p->update_plain();
    return PLANT_OK;
}

int plant_add_hand(plant_t *p, double t0_s, double ramp_s, double hold_s, double h_m, double alpha_rad)
{
    if (p == nullptr || !is_finite(t0_s) || !is_finite(ramp_s) || !is_finite(hold_s) || ramp_s < 0.0 || hold_s < 0.0 ||
        !is_finite(h_m) || !is_finite(alpha_rad))
        return PLANT_ERR_ARG;
    if (p->n_hands >= kMaxDisturbances) return PLANT_ERR_FULL;
    p->hands[p->n_hands++] = Hand{t0_s, ramp_s, hold_s, {h_m, alpha_rad}, false, {0.0, 0.0}};
    p->update_plain();
    return PLANT_OK;
}

int plant_inject_encoder_glitch(plant_t *p, plant_enc_t channel, uint64_t at_tick, int32_t jump_counts,
                                uint64_t duration_ticks)
{
    if (p == nullptr || channel < 0 || channel >= PLANT_ENC_COUNT) return PLANT_ERR_ARG;
    if (p->n_glitches >= kMaxFaults) return PLANT_ERR_FULL;
    p->glitches[p->n_glitches++] = Fault{channel, at_tick, duration_ticks, jump_counts};
    p->update_enc_plain();
    return PLANT_OK;
}

int plant_inject_encoder_dropout(plant_t *p, plant_enc_t channel, uint64_t at_tick, uint64_t duration_ticks)
{
    if (p == nullptr || channel < 0 || channel >= PLANT_ENC_COUNT) return PLANT_ERR_ARG;
    if (p->n_dropouts >= kMaxFaults) return PLANT_ERR_FULL;
    p->dropouts[p->n_dropouts++] = Fault{channel, at_tick, duration_ticks, 0};
    p->update_enc_plain();
    return PLANT_OK;
}

int plant_linear_matrices(const plant_t *p, double u_mps, double A[PLANT_N_STATES * PLANT_N_STATES],
                          double B[PLANT_N_STATES])
{
    if (p == nullptr || A == nullptr || B == nullptr || !is_finite(u_mps) || u_mps < 0.0) return PLANT_ERR_ARG;
    Eigen::Matrix<double, 12, 12> Am;
    Eigen::Matrix<double, 12, 1> Bm;
    p->aero.state_space(u_mps, Am, Bm);
    for (int i = 0; i < 12; ++i) {
        for (int j = 0; j < 12; ++j) A[12 * i + j] = Am(i, j);
        B[i] = Bm(i);
    }
    return PLANT_OK;
}

void plant_encoder_resolution(const plant_t *p, double res[PLANT_ENC_COUNT])
{
    if (p == nullptr || res == nullptr) return;
    res[0] = p->res[0];
    res[1] = p->res[1];
}

} // extern "C"
