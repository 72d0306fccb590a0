/* Generated gain headers compile under the core's flags and pass the firmware's own validation. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "gains.h"
#include "gains_default.h"
#include "gains_paper.h"

static double scratch[2][GAINS_MAX_STATES * GAINS_MAX_STATES];

static void test_default_schedule_passes_firmware_validation(void **unused)
{
    (void)unused;
    const gains_params_t p = {.tick_hz = 1000.0f};
    assert_int_equal(gains_set_validate(&gains_default, &p, scratch), GAINS_OK);
    assert_true(gains_default.n_entries > 1);
}

static void test_paper_set_passes_firmware_validation_and_covers_16_to_24(void **unused)
{
    (void)unused;
    const gains_params_t p = {.tick_hz = 1000.0f};
    assert_int_equal(gains_set_validate(&gains_paper, &p, scratch), GAINS_OK);
    assert_int_equal(gains_set_find(&gains_paper, 16.0f), 0);
    assert_int_equal(gains_set_find(&gains_paper, 24.0f), 0);
}

static void test_default_schedule_covers_1_to_35_mps(void **unused)
{
    (void)unused;
    for (float u = 1.0f; u <= 35.0f; u += 0.25f) assert_true(gains_set_find(&gains_default, u) >= 0);
}

static void test_one_flipped_float_is_caught_by_the_digest(void **unused)
{
    (void)unused;
    const gains_params_t p = {.tick_hz = 1000.0f};
    static gains_set_t s;
    memcpy(&s, &gains_paper, sizeof s);
    s.entry[0].K[0] = s.entry[0].K[0] * (1.0f + 1e-6f);
    s.entry[0].K_q[0] = s.entry[0].K_q[0]; /* quantised copy still within one LSB */
    assert_int_not_equal(gains_set_validate(&s, &p, scratch), GAINS_OK);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_default_schedule_passes_firmware_validation),
        cmocka_unit_test(test_paper_set_passes_firmware_validation_and_covers_16_to_24),
        cmocka_unit_test(test_default_schedule_covers_1_to_35_mps),
        cmocka_unit_test(test_one_flipped_float_is_caught_by_the_digest),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
