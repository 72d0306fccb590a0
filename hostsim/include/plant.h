/* hostsim C API: the wind-tunnel rig (pitch-plunge wing + flap servo + encoders) as a simulator. */
#ifndef HOSTSIM_PLANT_H
#define HOSTSIM_PLANT_H

/*
 * The plant is the "truth model" the firmware runs against (spec: plant-model.md). Physics is
 * implemented here independently of the Python design model; tests hold the two together.
 *
 * Conventions (Theodorsen): h positive down [m], alpha positive nose up [rad], beta positive
 * trailing edge down [rad]. The 12-state vector is the contract of plant-model.md section 4:
 *   x = [h, alpha, beta, h', alpha', beta', zeta_h1, zeta_a1, zeta_b1, zeta_h2, zeta_a2, zeta_b2]
 * Matrices are row-major doubles.
 *
 * Time: one plant_step() advances one control tick (1/tick_hz) with `substeps` fixed RK4
 * sub-steps. Everything the firmware sees at tick k (encoder counts) is evaluated at the end of
 * step k; a pulse written before plant_step() is what the servo can latch during that step.
 *
 * Errors: functions that can fail return 0 or a negative PLANT_ERR_* code. plant_create() also
 * writes a one-line message into errbuf. Nothing allocates after plant_create() except
 * plant_set_airspeed_profile().
 */

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct plant plant_t; /* opaque */

enum {
    PLANT_OK = 0,
    PLANT_ERR_ARG = -1,    /* bad argument (NULL, NaN, out of range) */
    PLANT_ERR_MODEL = -2,  /* model file unreadable, missing/wrong key, bad value */
    PLANT_ERR_CONFIG = -3, /* bad plant_config_t */
    PLANT_ERR_FULL = -4,   /* no room for another disturbance/fault */
    PLANT_ERR_NOMEM = -5
};

#define PLANT_N_STATES 12

/* Encoder channels. */
typedef enum { PLANT_ENC_PLUNGE = 0, PLANT_ENC_PITCH = 1, PLANT_ENC_COUNT } plant_enc_t;

/* Status flags (bit masks) from plant_get_flags() / plant_get_latched_flags(). */
enum {
    PLANT_FLAG_STALL = 1u << 0,        /* alpha beyond +stall_positive / -stall_negative */
    PLANT_FLAG_STOP_PLUNGE = 1u << 1,  /* plunge at its hard stop */
    PLANT_FLAG_STOP_PITCH = 1u << 2,   /* pitch at its hard stop */
    PLANT_FLAG_SERVO_RATE = 1u << 3,   /* flap moving at its rate limit */
    PLANT_FLAG_SERVO_TRAVEL = 1u << 4, /* flap command clamped or flap at its travel limit */
    PLANT_FLAG_STICK_PLUNGE = 1u << 5, /* plunge held by stiction */
    PLANT_FLAG_STICK_PITCH = 1u << 6   /* pitch held by stiction */
};

/* Airspeed profile interpolation. */
typedef enum {
    PLANT_PROFILE_LINEAR = 0, /* piecewise linear between breakpoints, held flat outside */
    PLANT_PROFILE_STEPS = 1,  /* u_mps[i] from t_s[i] until t_s[i+1]; u_mps[0] before t_s[0] */
    PLANT_PROFILE_COUNT
} plant_profile_t;

/* Simulation options. Physics values all come from the model file; these only choose what is
 * simulated and how finely. Get defaults from plant_config_default(). */
typedef struct plant_config {
    double tick_hz;   /* control tick rate [Hz]; default 1000 */
    int32_t substeps; /* fixed RK4 sub-steps per tick, 1..1000; default 1 (4 in runs before the transition matrices) */
    double pwm_frame_hz;                          /* servo frame rate, 50..333 Hz; 0 (default): model file */
    int32_t servo_ideal;                          /* 1: beta_com goes straight into the linear servo ODE of
                                       A, B (no frame hold, limits, quantisation); default 0 */
    int32_t nonlinear_cam;                        /* 1: pitch restoring moment k_alpha(alpha)*alpha; default 0 */
    int32_t friction;                             /* 1: Coulomb friction + stiction (model file magnitudes); 1 */
    int32_t hard_stops;                           /* 1: inelastic plunge/pitch stops; default 1 */
    double encoder_noise_counts[PLANT_ENC_COUNT]; /* Gaussian noise std dev [counts]; 0 */
    uint64_t noise_seed;                          /* seed of the encoder noise generator; default 1 */
    int32_t rk4_stages;                           /* 1: every sub-step through the four right-hand-side stages
                                       of RK4; 0 (default): the same RK4 step as precomputed
                                       transition matrices wherever the right-hand side is
                                       affine over it (plant.cpp Transition), rounding apart */
} plant_config_t;

/* Defaults: 1 kHz tick, 1 RK4 sub-step (by the transition matrices where they apply), frame
 * rate from the model file, full servo, linear cam, friction and hard stops on, no encoder
 * noise. */
plant_config_t plant_config_default(void);

/* Loads the rig model file (TOML; every key required), builds a plant at rest (x = 0) with
 * airspeed 0 and the servo at neutral. On failure *out is NULL and errbuf holds the reason. */
int plant_create(const char *model_path, const plant_config_t *config, plant_t **out, char *errbuf, size_t errlen);
void plant_destroy(plant_t *plant);

/* Airspeed as a time profile (breakpoints t_s ascending, u_mps >= 0); n = 1 is constant. */
int plant_set_airspeed_profile(plant_t *plant, const double *t_s, const double *u_mps, size_t n, plant_profile_t mode);
/* Sets the 12 states now (lag states usually 0); gust lag states are cleared. */
int plant_set_initial_state(plant_t *plant, const double x[PLANT_N_STATES]);
/* The operator's hand before a release, for tick k of a pre-roll of preroll_ticks ticks (the
 * firmware has zeroed its encoders with the wing at rest): over the first 80 % the hand moves
 * the wing from rest to (ic_h_m, ic_alpha_rad) along a half cosine, with the matching
 * velocities so the encoders see a physical motion, then holds it there in steady flow (every
 * aerodynamic lag state at its equilibrium q_j / p_i) through k = preroll_ticks, the release
 * instant (t = 0: the wing is at rest there); after that it has let go and this does nothing (nor for a zero initial condition). The servo's states
 * are not the hand's and are kept. Call once per tick before plant_step(): every program that
 * releases the wing (host firmware, runner, plant server) moves it the same way. */
int plant_hand_preroll(plant_t *plant, long k, long preroll_ticks, double tick_hz, double ic_h_m, double ic_alpha_rad);

/* Servo input: pulse width [us]; beta_deg = (pulse_us - pulse_neutral_us) / pulse_us_per_deg.
 * The newest value is latched at the next PWM frame edge (unless servo_ideal). */
int plant_write_servo_pulse_us(plant_t *plant, double pulse_us);
/* The same input as a board's integer pulse [ns]: what plant_write_servo_pulse_us(plant,
 * pulse_ns / 1000.0) does, bit for bit, with the division done only where a frame latches it
 * (a board writes a pulse every tick, the servo takes one per PWM frame). */
int plant_write_servo_pulse_ns(plant_t *plant, uint32_t pulse_ns);
/* Same input as an angle [rad] (bypasses only the pulse calibration). */
int plant_write_flap_command_rad(plant_t *plant, double beta_com_rad);

/* Advances one control tick. */
int plant_step(plant_t *plant);

/* Raw 16-bit wrapping encoder counters, [plunge, pitch]: round(q/resolution) mod 2^16, zero at
 * the rest position, with noise/glitch/dropout applied, as sampled at the end of the last tick. */
void plant_read_encoders(const plant_t *plant, uint16_t counts[PLANT_ENC_COUNT]);
void plant_get_state(const plant_t *plant, double x[PLANT_N_STATES]);
/* The first n states only (n clamped to 0..PLANT_N_STATES; x[n..] untouched): the runner's
 * batch mode reads h and alpha every tick. */
void plant_get_state_head(const plant_t *plant, double *x, int n);
/* The flap command the servo currently acts on [rad] (after latch, clamp, quantisation). */
double plant_servo_command_rad(const plant_t *plant);
double plant_airspeed_mps(const plant_t *plant);
double plant_time_s(const plant_t *plant);
uint64_t plant_tick(const plant_t *plant);
/* Sub-steps taken so far by the transition matrices (not the four RK4 stages; rk4_stages). */
uint64_t plant_transition_steps(const plant_t *plant);  /* completed steps */
uint32_t plant_get_flags(const plant_t *plant);         /* flags seen during the last tick */
uint32_t plant_get_latched_flags(const plant_t *plant); /* OR of all flags since creation */

/* Disturbances (at most 16 of each kind).
 * Gust: vertical gust velocity w(t) [m/s, positive up], "1 - cos" shape
 *   w = peak/2 (1 - cos(2 pi (t - t0)/duration)) for t0 <= t <= t0 + duration,
 * added to the 3/4-chord downwash Q and passed through the same Jones lag as Q (two extra
 * internal states), i.e. an angle-of-attack increment w/U.
 * Impulse: rectangular generalised force pulse from t0 for duration: force_n on plunge
 * (positive down, like h) and moment_nm on pitch (positive nose up). */
int plant_add_gust(plant_t *plant, double t0_s, double duration_s, double peak_mps);
int plant_add_impulse(plant_t *plant, double t0_s, double duration_s, double force_n, double moment_nm);
/* Hand (experiment C, a person pushing the wing): from t0 a spring-damper hand (20x the rig's
 * plunge and pitch springs, critically damped per axis) grips the wing where it is, pulls its
 * target to (h_m, alpha_rad) along a half cosine over ramp_s, holds it there for hold_s, then
 * lets go. A force, not a clamp: both axes keep answering the coupling, so both encoders move. */
int plant_add_hand(plant_t *plant, double t0_s, double ramp_s, double hold_s, double h_m, double alpha_rad);

/* Encoder faults (at most 8 per kind), by tick index k (counts sampled after step k):
 * glitch: jump_counts added to the channel for ticks [at_tick, at_tick + duration_ticks)
 *   (duration 0: a permanent offset, like lost counts);
 * dropout: the counter stays frozen at its tick at_tick - 1 value for the same window. */
int plant_inject_encoder_glitch(plant_t *plant, plant_enc_t channel, uint64_t at_tick, int32_t jump_counts,
                                uint64_t duration_ticks);
int plant_inject_encoder_dropout(plant_t *plant, plant_enc_t channel, uint64_t at_tick, uint64_t duration_ticks);

/* The linear 12-state model at airspeed u_mps: A (12x12) and B (12x1), row-major.
 * C = [I2 0] (encoders) and D = 0 are implied. */
int plant_linear_matrices(const plant_t *plant, double u_mps, double A[PLANT_N_STATES * PLANT_N_STATES],
                          double B[PLANT_N_STATES]);

/* Encoder resolutions from the model file [m/count, rad/count]. */
void plant_encoder_resolution(const plant_t *plant, double res[PLANT_ENC_COUNT]);

#ifdef __cplusplus
}
#endif
#endif
