// Linear aeroelastic model of the rig: Theodorsen loads with R. T. Jones' lag states.
#pragma once

#include <Eigen/Dense>

#include "rig_model.hpp"

namespace hostsim
{

// Theodorsen's T-functions of the flap hinge c (and elastic axis a for T9), NACA 496.
struct TFunctions {
    double T1, T3, T4, T5, T7, T8, T9, T10, T11, T12;
};
TFunctions theodorsen_t(double c, double a);

// Second-order form at airspeed U, all loads moved to the left:
//   M q'' + C q' + K q + G zeta + e_gust * g = F u,   q = [h, alpha, beta]
// where zeta = [zeta_h1, zeta_a1, zeta_b1, zeta_h2, zeta_a2, zeta_b2] and, for a vertical gust
// w (positive up), g = 0.5 w + sum_i A_i p_i zeta_gi with zeta_gi' = -p_i zeta_gi + w.
// Row 3 is the servo: beta'' + 2 zeta wn beta' + wn^2 beta = wn^2 u. K holds the *linear* cam.
struct SecondOrder {
    Eigen::Matrix3d M, C, K;
    Eigen::Matrix<double, 3, 6> G;
    Eigen::Vector3d F, e_gust;
    double p[2]; // dimensional lag poles [1/s]
    double A[2]; // Jones amplitudes
    double c0;   // Jones constant term 1 - A[0] - A[1]
};

class Aeroelastic
{
  public:
    explicit Aeroelastic(const RigParams &rig);
    SecondOrder at(double u_mps) const;
    // 12-state A (12x12), B (12x1) in the state order of plant-model.md section 4.
    void state_space(double u_mps, Eigen::Matrix<double, 12, 12> &A, Eigen::Matrix<double, 12, 1> &B) const;
    const Eigen::Matrix3d &mass() const { return M_; }
    const Eigen::Matrix3d &mass_inverse() const { return Minv_; }
    const TFunctions &t() const { return t_; }

  private:
    RigParams rig_;
    TFunctions t_;
    Eigen::Matrix3d M_, Minv_; // mass matrix (structure + aerodynamic added mass) is U-free
};

} // namespace hostsim
