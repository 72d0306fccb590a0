// Builds M, C(U), K(U), G(U) of the pitch-plunge-flap section and the 12-state A(U), B(U).
//
// Equations (plant-model.md sections 3-4, Theodorsen sign conventions, per unit span times
// span):
//   m_T h'' + S_a a'' + c_h h' + k_h h = -L span
//   S_a h'' + I_a a'' + c_a a' + k_a a = M_a span
//   beta'' + 2 zeta wn beta' + wn^2 beta = wn^2 beta_com
//   L   = rho b^2 [pi h'' + pi U a' - pi b a a'' - U T4 beta' - T1 b beta''] + 2 pi rho U b C{Q}
//   M_a = -rho b^2 [-pi a b h'' + pi (1/2 - a) U b a' + pi b^2 (1/8 + a^2) a''
//                   + (T4 + T10) U^2 beta + (T1 - T8 - (c - a) T4 + T11/2) U b beta'
//                   - (T7 + (c - a) T1) b^2 beta''] + 2 pi rho U b^2 (a + 1/2) C{Q}
//   Q = qpos . q + qvel . q',  qpos = [0, U, U T10/pi],  qvel = [1, b(1/2 - a), b T11/(2 pi)]
//   C{Q} = 1/2 Q + sum_i A_i p_i (1/(s + p_i)) Q,   p_i = pole_i U / b
//   (1/(s + p_i)) Q = sum_j qpos_j zeta_ji + qvel_j (q_j - p_i zeta_ji),  zeta_ji' = -p_i zeta_ji + q_j
#include "aeroelastic.hpp"

#include <cmath>

namespace hostsim
{

TFunctions theodorsen_t(double c, double a)
{
    const double mu = std::acos(c);
    const double r = std::sqrt(1.0 - c * c);
    TFunctions t;
    t.T1 = -r * (2.0 + c * c) / 3.0 + c * mu;
    t.T3 = -(0.125 + c * c) * mu * mu + 0.25 * c * r * mu * (7.0 + 2.0 * c * c) -
        0.125 * (1.0 - c * c) * (5.0 * c * c + 4.0);
    t.T4 = -mu + c * r;
    t.T5 = -(1.0 - c * c) - mu * mu + 2.0 * c * r * mu;
    t.T7 = -(0.125 + c * c) * mu + 0.125 * c * r * (7.0 + 2.0 * c * c);
    t.T8 = -r * (2.0 * c * c + 1.0) / 3.0 + c * mu;
    t.T9 = 0.5 * (r * r * r / 3.0 + a * t.T4);
    t.T10 = r + mu;
    t.T11 = mu * (1.0 - 2.0 * c) + r * (2.0 - c);
    t.T12 = r * (2.0 + c) - mu * (2.0 * c + 1.0);
    return t;
}

Aeroelastic::Aeroelastic(const RigParams &rig) : rig_(rig), t_(theodorsen_t(rig.flap_hinge_c, rig.elastic_axis_a))
{
    const double b = rig.semichord_m, a = rig.elastic_axis_a, c = rig.flap_hinge_c;
    const double rho = rig.density_kg_m3, span = rig.span_m, pi = M_PI;
    const double x_alpha = (rig.cg_aft_of_leading_edge_m - b * (1.0 + a)) / b;
    const double S_alpha = rig.wing_mass_kg * x_alpha * b;
    const double rb2 = rho * b * b;
    M_.setZero();
    // Structure.
    M_(0, 0) = rig.plunge_mass_kg;
    M_(0, 1) = S_alpha;
    M_(1, 0) = S_alpha;
    M_(1, 1) = rig.pitch_inertia_kg_m2;
    M_(2, 2) = 1.0;
    // Non-circulatory (added-mass) loads: +L span on the plunge row, -M_a span on the pitch row.
    M_(0, 0) += span * rb2 * pi;
    M_(0, 1) += span * rb2 * (-pi * b * a);
    M_(0, 2) += span * rb2 * (-t_.T1 * b);
    M_(1, 0) += span * rb2 * (-pi * a * b);
    M_(1, 1) += span * rb2 * (pi * b * b * (0.125 + a * a));
    M_(1, 2) += span * rb2 * (-(t_.T7 + (c - a) * t_.T1) * b * b);
    Minv_ = M_.inverse();
}

SecondOrder Aeroelastic::at(double U) const
{
    const RigParams &g = rig_;
    const double b = g.semichord_m, a = g.elastic_axis_a, c = g.flap_hinge_c;
    const double rho = g.density_kg_m3, span = g.span_m, pi = M_PI;
    const double rb2 = rho * b * b;
    const TFunctions &t = t_;
    SecondOrder s;
    s.M = M_;
    s.A[0] = g.jones_amplitudes[0];
    s.A[1] = g.jones_amplitudes[1];
    s.c0 = 1.0 - s.A[0] - s.A[1];
    s.p[0] = g.jones_poles[0] * U / b;
    s.p[1] = g.jones_poles[1] * U / b;

    const double wn = g.servo_wn_rad_s, zeta = g.servo_zeta;
    s.C = Eigen::Matrix3d::Zero();
    s.K = Eigen::Matrix3d::Zero();
    s.C(0, 0) = g.plunge_damping_kg_per_s;
    s.C(1, 1) = g.pitch_damping_kg_m2_per_s;
    s.C(2, 2) = 2.0 * zeta * wn;
    s.K(0, 0) = g.plunge_stiffness_n_per_m;
    s.K(1, 1) = g.pitch_stiffness_nm_per_rad;
    s.K(2, 2) = wn * wn;
    s.F = Eigen::Vector3d(0.0, 0.0, wn * wn);

    // Non-circulatory velocity and stiffness terms. L row (+span), M_a row (-span, and M_a
    // itself carries a leading minus, so these enter with +span).
    s.C(0, 1) += span * rb2 * pi * U;
    s.C(0, 2) += span * rb2 * (-U * t.T4);
    s.C(1, 1) += span * rb2 * pi * (0.5 - a) * U * b;
    s.C(1, 2) += span * rb2 * (t.T1 - t.T8 - (c - a) * t.T4 + 0.5 * t.T11) * U * b;
    s.K(1, 2) += span * rb2 * (t.T4 + t.T10) * U * U;

    // Circulatory: factor times C{Q}; lift on row 0 (+span), moment on row 1 (-span).
    const Eigen::Vector3d qpos(0.0, U, U * t.T10 / pi);
    const Eigen::Vector3d qvel(1.0, b * (0.5 - a), b * t.T11 / (2.0 * pi));
    const double f_lift = 2.0 * pi * rho * U * b;
    const double f_mom = 2.0 * pi * rho * U * b * b * (a + 0.5);
    const Eigen::Vector3d row(span * f_lift, -span * f_mom, 0.0);
    // C{Q} = cq_k . q + cq_c . q' + cq_z . zeta, with Jones' constant term c0 = 1 - sum A_i
    // (C(s) = c0 + sum A_i p_i / (s + p_i); 0.5 only for amplitudes summing to 0.5).
    const double c0 = s.c0;
    Eigen::Vector3d cq_k = c0 * qpos;
    const Eigen::Vector3d cq_c = c0 * qvel;
    Eigen::Matrix<double, 1, 6> cq_z;
    for (int i = 0; i < 2; ++i) {
        const double w = s.A[i] * s.p[i];
        cq_k += w * qvel;
        cq_z.segment<3>(3 * i) = (w * (qpos - s.p[i] * qvel)).transpose();
    }
    s.K += row * cq_k.transpose();
    s.C += row * cq_c.transpose();
    s.G = row * cq_z;
    s.e_gust = row;
    return s;
}

void Aeroelastic::state_space(double U, Eigen::Matrix<double, 12, 12> &A, Eigen::Matrix<double, 12, 1> &B) const
{
    const SecondOrder s = at(U);
    A.setZero();
    B.setZero();
    A.block<3, 3>(0, 3) = Eigen::Matrix3d::Identity();
    A.block<3, 3>(3, 0) = -Minv_ * s.K;
    A.block<3, 3>(3, 3) = -Minv_ * s.C;
    A.block<3, 6>(3, 6) = -Minv_ * s.G;
    for (int i = 0; i < 2; ++i) {
        A.block<3, 3>(6 + 3 * i, 0) = Eigen::Matrix3d::Identity();
        A.block<3, 3>(6 + 3 * i, 6 + 3 * i) = -s.p[i] * Eigen::Matrix3d::Identity();
    }
    B.segment<3>(3) = Minv_ * s.F;
}

} // namespace hostsim
