/* hostsim C API test under ASan/UBSan: argument checks, error messages, a full-feature run. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "plant.h"

static const double kPi = 3.14159265358979323846;

static plant_t *make(const plant_config_t *cfg)
{
    plant_t *p = NULL;
    char err[256] = "";
    int rc = plant_create(HOSTSIM_MODEL_PATH, cfg, &p, err, sizeof err);
    if (rc != PLANT_OK) fail_msg("plant_create: %s", err);
    return p;
}

static void test_create_at_rest_reads_zero_counts(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    plant_t *p = make(&cfg);
    uint16_t c[PLANT_ENC_COUNT] = {1, 1};
    plant_read_encoders(p, c);
    assert_int_equal(c[0], 0);
    assert_int_equal(c[1], 0);
    assert_true(plant_time_s(p) == 0.0);
    for (int i = 0; i < 10; ++i) assert_int_equal(plant_step(p), PLANT_OK);
    assert_int_equal(plant_tick(p), 10);
    assert_true(fabs(plant_time_s(p) - 0.01) < 1e-15);
    double x[PLANT_N_STATES];
    plant_get_state(p, x);
    for (int i = 0; i < PLANT_N_STATES; ++i) assert_true(x[i] == 0.0);
    plant_destroy(p);
}

static void test_hand_preroll_moves_holds_then_lets_go(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    plant_t *p = make(&cfg);
    const long pre = 500, hold = 400; /* the hand moves over 80 % of the pre-roll */
    double x[PLANT_N_STATES];
    assert_int_equal(plant_hand_preroll(p, 0, pre, 1000.0, 0.01, 0.02), PLANT_OK);
    plant_get_state(p, x);
    assert_true(x[0] == 0.0 && x[1] == 0.0); /* starts at rest */
    assert_int_equal(plant_hand_preroll(p, hold / 2, pre, 1000.0, 0.01, 0.02), PLANT_OK);
    plant_get_state(p, x);
    assert_true(fabs(x[0] - 0.005) < 1e-15 && fabs(x[1] - 0.01) < 1e-15);
    assert_true(fabs(x[3] - 0.5 * kPi / 0.4 * 0.01) < 1e-12); /* the half cosine's peak speed */
    assert_int_equal(plant_hand_preroll(p, hold + 10, pre, 1000.0, 0.01, 0.02), PLANT_OK);
    plant_get_state(p, x);
    assert_true(x[0] == 0.01 && x[1] == 0.02 && x[3] == 0.0 && x[4] == 0.0); /* held */
    /* the release tick k = pre still holds (t = 0: the wing at rest in steady flow) */
    for (int i = 0; i < 5; ++i) assert_int_equal(plant_step(p), PLANT_OK);
    assert_int_equal(plant_hand_preroll(p, pre, pre, 1000.0, 0.01, 0.02), PLANT_OK);
    plant_get_state(p, x);
    assert_true(x[0] == 0.01 && x[1] == 0.02 && x[3] == 0.0 && x[4] == 0.0);
    for (int i = 0; i < 5; ++i) assert_int_equal(plant_step(p), PLANT_OK);
    plant_get_state(p, x);
    { /* the first n states: the same values, nothing past n (n clamped) */
        double y[PLANT_N_STATES + 1];
        for (int i = 0; i <= PLANT_N_STATES; ++i) y[i] = -7.0;
        plant_get_state_head(p, y, 2);
        assert_true(y[0] == x[0] && y[1] == x[1] && y[2] == -7.0);
        plant_get_state_head(p, y, 0);
        plant_get_state_head(p, y, -3);
        assert_true(y[2] == -7.0);
        plant_get_state_head(p, y, PLANT_N_STATES + 1);
        for (int i = 0; i < PLANT_N_STATES; ++i) assert_true(y[i] == x[i]);
        assert_true(y[PLANT_N_STATES] == -7.0);
        plant_get_state_head(NULL, y, 2);
        plant_get_state_head(p, NULL, 2);
    }
    const double h_free = x[0];
    assert_true(h_free != 0.01);
    assert_int_equal(plant_hand_preroll(p, pre + 1, pre, 1000.0, 0.01, 0.02), PLANT_OK); /* let go */
    plant_get_state(p, x);
    assert_true(x[0] == h_free);
    assert_int_equal(plant_hand_preroll(p, 0, pre, 0.0, 0.01, 0.02), PLANT_ERR_ARG);
    plant_destroy(p);
}

static void test_missing_model_file_is_an_error_with_message(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    plant_t *p = (plant_t *)&cfg; /* must be overwritten with NULL */
    char err[256] = "";
    assert_int_equal(plant_create("/nonexistent/rig.toml", &cfg, &p, err, sizeof err), PLANT_ERR_MODEL);
    assert_null(p);
    assert_non_null(strstr(err, "/nonexistent/rig.toml"));
    /* A short buffer is truncated, not overrun. */
    char tiny[8];
    assert_int_equal(plant_create("/nonexistent/rig.toml", &cfg, &p, tiny, sizeof tiny), PLANT_ERR_MODEL);
    assert_int_equal(strlen(tiny), sizeof tiny - 1);
}

/* A pulse in ns is the pulse in us it stands for (ns / 1000.0): the same bits over a run whose
 * pulse changes every tick (the frames latch one in 20), through the servo's limits. */
static void test_pulse_ns_flies_as_the_same_pulse_in_us(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    cfg.nonlinear_cam = 1;
    plant_t *a = make(&cfg), *b = make(&cfg);
    const double t0 = 0.0, u0 = 18.0;
    assert_int_equal(plant_set_airspeed_profile(a, &t0, &u0, 1, PLANT_PROFILE_LINEAR), PLANT_OK);
    assert_int_equal(plant_set_airspeed_profile(b, &t0, &u0, 1, PLANT_PROFILE_LINEAR), PLANT_OK);
    assert_int_equal(plant_write_servo_pulse_ns(NULL, 1500000u), PLANT_ERR_ARG);
    double xa[PLANT_N_STATES], xb[PLANT_N_STATES];
    int moved = 0;
    for (int k = 0; k < 3000; ++k) {
        const uint32_t ns = (uint32_t)(1500000 + 400000 * sin(0.011 * k) + (k % 7) * 333);
        assert_int_equal(plant_write_servo_pulse_us(a, ns / 1000.0), PLANT_OK);
        assert_int_equal(plant_write_servo_pulse_ns(b, ns), PLANT_OK);
        assert_int_equal(plant_step(a), PLANT_OK);
        assert_int_equal(plant_step(b), PLANT_OK);
        plant_get_state(a, xa);
        plant_get_state(b, xb);
        assert_memory_equal(xa, xb, sizeof xa);
        assert_true(plant_servo_command_rad(a) == plant_servo_command_rad(b));
        moved |= fabs(xa[2]) > 0.1;
    }
    assert_true(moved);
    plant_destroy(a);
    plant_destroy(b);
}

static void test_bad_arguments_are_rejected(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    plant_t *p = NULL;
    assert_int_equal(plant_create(HOSTSIM_MODEL_PATH, NULL, &p, NULL, 0), PLANT_ERR_ARG);
    cfg.substeps = 0;
    assert_int_equal(plant_create(HOSTSIM_MODEL_PATH, &cfg, &p, NULL, 0), PLANT_ERR_CONFIG);
    cfg = plant_config_default();
    cfg.pwm_frame_hz = 400.0;
    assert_int_equal(plant_create(HOSTSIM_MODEL_PATH, &cfg, &p, NULL, 0), PLANT_ERR_CONFIG);
    cfg = plant_config_default();
    p = make(&cfg);
    assert_int_equal(plant_write_servo_pulse_us(p, NAN), PLANT_ERR_ARG);
    assert_int_equal(plant_write_flap_command_rad(p, INFINITY), PLANT_ERR_ARG);
    const double t[2] = {1.0, 0.5}, u[2] = {1.0, 2.0};
    assert_int_equal(plant_set_airspeed_profile(p, t, u, 2, PLANT_PROFILE_LINEAR), PLANT_ERR_ARG);
    assert_int_equal(plant_set_airspeed_profile(p, t, u, 0, PLANT_PROFILE_LINEAR), PLANT_ERR_ARG);
    assert_int_equal(plant_set_airspeed_profile(p, t, u, 1, PLANT_PROFILE_COUNT), PLANT_ERR_ARG);
    assert_int_equal(plant_inject_encoder_glitch(p, PLANT_ENC_COUNT, 0, 1, 1), PLANT_ERR_ARG);
    assert_int_equal(plant_add_gust(p, 0.0, 0.0, 1.0), PLANT_ERR_ARG);
    for (int i = 0; i < 8; ++i) assert_int_equal(plant_inject_encoder_dropout(p, PLANT_ENC_PITCH, 5, 1), PLANT_OK);
    assert_int_equal(plant_inject_encoder_dropout(p, PLANT_ENC_PITCH, 5, 1), PLANT_ERR_FULL);
    double A[PLANT_N_STATES * PLANT_N_STATES], B[PLANT_N_STATES];
    assert_int_equal(plant_linear_matrices(p, -1.0, A, B), PLANT_ERR_ARG);
    assert_int_equal(plant_linear_matrices(p, 19.06, A, B), PLANT_OK);
    assert_true(A[3 * 12 + 0] < 0.0); /* -k_h/m dominates h'' from h */
    assert_true(fabs(B[5] - 2500.0) < 1e-9);
    assert_int_equal(plant_step(NULL), PLANT_ERR_ARG);
    plant_destroy(p);
    plant_destroy(NULL);
}

/* Every option at once, through the flutter speed, with a pulse-width controller-like input:
 * the sanitizers watch for memory and UB errors; the state must stay finite and bounded. */
static void test_full_feature_run_stays_finite_and_inside_stops(void **st)
{
    (void)st;
    plant_config_t cfg = plant_config_default();
    cfg.nonlinear_cam = 1;
    cfg.encoder_noise_counts[0] = 1.0;
    cfg.encoder_noise_counts[1] = 1.0;
    cfg.pwm_frame_hz = 333.0;
    plant_t *p = make(&cfg);
    const double t[3] = {0.0, 2.0, 3.0}, u[3] = {0.0, 25.0, 25.0};
    assert_int_equal(plant_set_airspeed_profile(p, t, u, 3, PLANT_PROFILE_LINEAR), PLANT_OK);
    assert_int_equal(plant_add_gust(p, 0.5, 0.2, 2.0), PLANT_OK);
    assert_int_equal(plant_add_impulse(p, 1.0, 0.01, 30.0, 0.5), PLANT_OK);
    assert_int_equal(plant_inject_encoder_glitch(p, PLANT_ENC_PLUNGE, 100, 30000, 2), PLANT_OK);
    double x[PLANT_N_STATES];
    for (int k = 0; k < 3000; ++k) {
        uint16_t c[PLANT_ENC_COUNT];
        plant_read_encoders(p, c);
        assert_int_equal(plant_write_servo_pulse_us(p, 1500.0 + 300.0 * sin(0.013 * k)), PLANT_OK);
        assert_int_equal(plant_step(p), PLANT_OK);
        plant_get_state(p, x);
        for (int i = 0; i < PLANT_N_STATES; ++i) assert_true(isfinite(x[i]));
        assert_true(fabs(x[0]) <= 0.04 + 1e-12);
        assert_true(fabs(x[1]) <= 28.0 * kPi / 180.0 + 1e-12);
        assert_true(fabs(x[2]) <= 32.0 * kPi / 180.0 + 1e-12);
        assert_true(fabs(x[5]) <= 4.75 + 1e-12);
    }
    assert_true(fabs(plant_airspeed_mps(p) - 25.0) < 1e-12);
    plant_destroy(p);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create_at_rest_reads_zero_counts),
        cmocka_unit_test(test_missing_model_file_is_an_error_with_message),
        cmocka_unit_test(test_hand_preroll_moves_holds_then_lets_go),
        cmocka_unit_test(test_pulse_ns_flies_as_the_same_pulse_in_us),
        cmocka_unit_test(test_bad_arguments_are_rejected),
        cmocka_unit_test(test_full_feature_run_stays_finite_and_inside_stops),
    };
    return cmocka_run_group_tests_name("hostsim_plant_capi", tests, NULL, NULL);
}
