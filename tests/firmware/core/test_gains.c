/* Gain store tests: validation, staged upload and commit, A/B persistence under power loss. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <cmocka.h>

#include "core_test_util.h"
#include "gains.h"

static const gains_params_t P = {1000.0f};

/* static storage for the big structs keeps the test stacks small under ASan */
static gains_state_t G;
static gains_set_t S;
static tu_flash_t F;

static void test_finalized_entry_validates(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_OK);
    assert_int_equal(e.Phi_q[0], (int32_t)lroundf(0.99f * 1073741824.0f));
}

static void test_entry_faults_are_each_detected(void **st)
{
    (void)st;
    gains_entry_t e;
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.PhiT[1] = NAN;
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_NONFINITE);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.PhiT[5] = 0.1f; /* outside the 2x2 block */
    gains_entry_finalize(&e);
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_PADDING);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.K[0] += 0.01f; /* changed after the digest */
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_QFMT);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.K_q[0] += 1; /* within one LSB: quantisation ok, digest not */
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_DIGEST);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.n_states = 17;
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_SIZE);
    tu_entry(&e, 20.0f, 10.0f, 1.0f);
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_AIRSPEED);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.tick_hz = 500.0f;
    gains_entry_finalize(&e);
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_TICK);
    tu_entry(&e, 10.0f, 20.0f, 1.0f);
    e.q.k = 30; /* K = 5 does not fit Q30: the copy saturates */
    e.K[1] = 5.0f;
    gains_entry_finalize(&e);
    assert_int_equal(gains_entry_validate(&e, &P), GAINS_ERR_QFMT);
}

static void test_schedule_must_be_ordered_and_non_overlapping(void **st)
{
    (void)st;
    tu_set(&S, 3);
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_OK);
    tu_entry(&S.entry[1], 14.0f, 18.0f, 1.0f); /* overlaps [10,15) */
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_ERR_AIRSPEED);
    tu_set(&S, 3);
    S.entry[2].q.x = 20;
    gains_entry_finalize(&S.entry[2]);
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_ERR_MISMATCH);
}

static void test_unstable_observer_loop_is_rejected(void **st)
{
    (void)st;
    tu_set(&S, 1);
    S.entry[0].LT[0] = 2.5f; /* 0.99 - 2.5: |eigenvalue| > 1 */
    S.entry[0].q.l = 28;
    gains_entry_finalize(&S.entry[0]);
    assert_int_equal(gains_entry_validate(&S.entry[0], &P), GAINS_OK); /* per-entry checks pass */
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_ERR_UNSTABLE);
    tu_set(&S, 1);
    S.entry[0].K[1] = -3.0f; /* 0.98 + 0.15 on the feedback loop */
    gains_entry_finalize(&S.entry[0]);
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_ERR_UNSTABLE);
}

/* A NaN reached the float-to-int quantisation before any finiteness check
 * (undefined behaviour; -fsanitize=float-cast-overflow aborts on it). */
static void test_nan_or_inf_in_an_entry_is_refused_before_quantisation(void **st)
{
    (void)st;
    const float bad[] = {NAN, INFINITY, -INFINITY};
    for (size_t i = 0; i < 3; i++) {
        tu_set(&S, 1);
        S.entry[0].PhiT[1] = bad[i];
        assert_int_equal(gains_entry_finalize(&S.entry[0]), GAINS_ERR_NONFINITE);
        tu_set(&S, 1);
        S.entry[0].K[15] = bad[i]; /* padding too */
        assert_int_equal(gains_entry_finalize(&S.entry[0]), GAINS_ERR_NONFINITE);
        tu_set(&S, 1);
        S.entry[0].airspeed_hi_m_s = bad[i];
        assert_int_equal(gains_entry_finalize(&S.entry[0]), GAINS_ERR_NONFINITE);
    }
}

/* Phi - L C formed in float cancelled to 0 where the exact value is 25 (the
 * L C product rounds by 25 at 2^30), so the float Schur test passed an observer with spectral
 * radius 25. The robust test forms it from exact products and refuses terms beyond 2^20, where
 * float rounding could hide a unit. */
static void test_observer_unstable_only_after_exact_arithmetic_is_rejected(void **st)
{
    (void)st;
    tu_set(&S, 1);
    gains_entry_t *e = &S.entry[0];
    memset(e->PhiT, 0, sizeof e->PhiT);
    memset(e->LT, 0, sizeof e->LT);
    memset(e->C, 0, sizeof e->C);
    e->PhiT[0] = 1073741824.0f; /* 2^30 */
    e->PhiT[17] = 0.25f;
    e->LT[0] = 32773.0f; /* L C = 2^30 - 25, which rounds to 2^30 in float */
    e->C[0] = 32763.0f;
    e->C[17] = 1.0f;
    e->Gamma[0] = 32768.0f; /* Gamma K = 2^30 exactly: the regulator loop is 0.25 I */
    e->Gamma[1] = 0.0f;
    e->K[0] = 32768.0f;
    e->K[1] = 0.0f;
    e->q = (gains_qfmt_t){.phi = 0, .gamma = 15, .l = 15, .c = 15, .k = 15, .x = 4, .y = 10, .u = 10};
    assert_int_equal(gains_entry_finalize(e), GAINS_OK);
    assert_int_equal(gains_entry_validate(e, &P), GAINS_OK); /* per-entry checks pass */
    float lc = e->LT[0] * e->C[0];
    assert_true(e->PhiT[0] - lc == 0.0f); /* what float arithmetic sees */
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_ERR_UNSTABLE);
    /* the designed sets of the fixture still pass the certified test */
    tu_set(&S, 3);
    assert_int_equal(gains_set_validate(&S, &P, G.scratch), GAINS_OK);
}

static void test_find_uses_half_open_intervals(void **st)
{
    (void)st;
    tu_set(&S, 2); /* [10,15) [15,20) */
    assert_int_equal(gains_set_find(&S, 9.99f), -1);
    assert_int_equal(gains_set_find(&S, 10.0f), 0);
    assert_int_equal(gains_set_find(&S, 15.0f), 1);
    assert_int_equal(gains_set_find(&S, 20.0f), -1);
    assert_int_equal(gains_set_find(&S, NAN), -1);
}

static void stage_all(const gains_set_t *s)
{
    for (uint16_t i = 0; i < s->n_entries; i++)
        assert_int_equal(gains_stage_entry(&G, &P, i, s->n_entries, s->name, s->hash, &s->entry[i]), GAINS_OK);
}

static void test_staged_set_swaps_only_on_commit_and_only_disarmed(void **st)
{
    (void)st;
    gains_init(&G);
    assert_int_equal(gains_active(&G)->n_entries, 0);
    tu_set(&S, 2);
    stage_all(&S);
    assert_int_equal(gains_active(&G)->n_entries, 0); /* not yet */
    assert_int_equal(gains_commit(&G, &P, 1), GAINS_ERR_ARMED);
    assert_int_equal(gains_active(&G)->n_entries, 0);
    assert_int_equal(gains_commit(&G, &P, 0), GAINS_OK);
    assert_int_equal(gains_active(&G)->n_entries, 2);
    assert_memory_equal(gains_active(&G)->hash, S.hash, GAINS_HASH_LEN);
    assert_int_equal(gains_commit(&G, &P, 0), GAINS_ERR_INCOMPLETE); /* nothing staged */
}

static void test_incomplete_or_mixed_uploads_do_not_commit(void **st)
{
    (void)st;
    gains_init(&G);
    tu_set(&S, 3);
    assert_int_equal(gains_stage_entry(&G, &P, 0, 3, S.name, S.hash, &S.entry[0]), GAINS_OK);
    assert_int_equal(gains_stage_entry(&G, &P, 2, 3, S.name, S.hash, &S.entry[2]), GAINS_ERR_INCOMPLETE);
    assert_int_equal(gains_commit(&G, &P, 0), GAINS_ERR_INCOMPLETE);
    uint8_t other[GAINS_HASH_LEN] = {1};
    assert_int_equal(gains_stage_entry(&G, &P, 1, 3, S.name, other, &S.entry[1]), GAINS_ERR_SET_HASH);
    gains_entry_t bad = S.entry[1];
    bad.digest[0] ^= 1;
    assert_int_equal(gains_stage_entry(&G, &P, 1, 3, S.name, S.hash, &bad), GAINS_ERR_DIGEST);
    assert_int_equal(gains_active(&G)->n_entries, 0);
}

static void test_save_then_load_restores_the_set(void **st)
{
    (void)st;
    gains_storage_t io = tu_storage(&F);
    gains_init(&G);
    tu_set(&S, 2);
    assert_int_equal(gains_install(&G, &P, &S), GAINS_OK);
    assert_int_equal(gains_save(&G, &io), GAINS_OK);
    gains_init(&G);
    assert_int_equal(gains_load(&G, &P, &io), GAINS_OK);
    assert_memory_equal(gains_active(&G), &S, sizeof S);
}

static void test_load_from_blank_storage_reports_no_valid_slot(void **st)
{
    (void)st;
    gains_storage_t io = tu_storage(&F);
    gains_init(&G);
    assert_int_equal(gains_load(&G, &P, &io), GAINS_ERR_NO_VALID_SLOT);
    assert_int_equal(gains_active(&G)->n_entries, 0);
}

static void test_newest_slot_wins_and_saves_alternate(void **st)
{
    (void)st;
    gains_storage_t io = tu_storage(&F);
    gains_init(&G);
    for (int k = 1; k <= 3; k++) {
        tu_set(&S, k);
        assert_int_equal(gains_install(&G, &P, &S), GAINS_OK);
        assert_int_equal(gains_save(&G, &io), GAINS_OK);
        assert_int_equal(G.save_seq, (uint32_t)k);
    }
    gains_init(&G);
    assert_int_equal(gains_load(&G, &P, &io), GAINS_OK);
    assert_int_equal(gains_active(&G)->n_entries, 3);
    assert_int_equal(G.save_seq, 3);
}

/* A save cut at byte b: storage must still yield the previous set (or the new one when the
 * whole record made it). Cut points: every byte of the header and the first/last 512 bytes of
 * the body and the CRC, plus every 97th byte in between. */
static void test_power_loss_at_any_byte_of_a_save_keeps_a_valid_set(void **st)
{
    (void)st;
    static gains_set_t old_set, new_set;
    tu_set(&old_set, 1);
    tu_set(&new_set, 2);
    const long total = (long)GAINS_RECORD_BYTES;
    int cuts = 0;
    for (long b = 0; b <= total; b++) {
        if (b > 512 && b < total - 512 && b % 97 != 0) continue;
        gains_storage_t io = tu_storage(&F);
        gains_init(&G);
        assert_int_equal(gains_install(&G, &P, &new_set), GAINS_OK);
        /* two earlier saves, so both slots hold something and the cut hits the older one */
        gains_state_t *g = &G;
        gains_set_t *a = &g->set[g->active];
        *a = old_set;
        assert_int_equal(gains_save(g, &io), GAINS_OK);
        assert_int_equal(gains_save(g, &io), GAINS_OK);
        *a = new_set;
        F.budget = b;
        int rc = gains_save(g, &io);
        F.budget = -1;
        gains_init(&G);
        assert_int_equal(gains_load(&G, &P, &io), GAINS_OK);
        const gains_set_t *got = gains_active(&G);
        if (rc == GAINS_OK)
            assert_int_equal(got->n_entries, 2);
        else
            assert_int_equal(got->n_entries, 1);
        cuts++;
    }
    assert_true(cuts > 1000);
}

static void test_corrupt_newest_slot_falls_back_to_older(void **st)
{
    (void)st;
    gains_storage_t io = tu_storage(&F);
    gains_init(&G);
    tu_set(&S, 1);
    gains_install(&G, &P, &S);
    gains_save(&G, &io); /* slot 0, seq 1 */
    tu_set(&S, 2);
    gains_install(&G, &P, &S);
    gains_save(&G, &io);                                /* slot 1, seq 2 */
    F.slot[1][GAINS_RECORD_HEADER_BYTES + 100] ^= 0x40; /* bit rot in the newest */
    gains_init(&G);
    assert_int_equal(gains_load(&G, &P, &io), GAINS_OK);
    assert_int_equal(gains_active(&G)->n_entries, 1);
}

static void test_storage_errors_are_reported(void **st)
{
    (void)st;
    gains_storage_t io = tu_storage(&F);
    gains_init(&G);
    assert_int_equal(gains_save(&G, &io), GAINS_ERR_EMPTY);
    tu_set(&S, 1);
    gains_install(&G, &P, &S);
    io.slot_size = 100;
    assert_int_equal(gains_save(&G, &io), GAINS_ERR_STORAGE);
}

static void test_crc32_matches_the_standard_check_value(void **st)
{
    (void)st;
    assert_int_equal(gains_crc32(0, "123456789", 9), 0xCBF43926u);
}

/* The store holds Phi and L by columns; the canonical bytes (digest) hold them by rows, as the
 * wire and the gain-set file do: Phi_ij at Phi[i*16 + j], L_im at L[i*2 + m]. */
static void test_phi_and_l_are_held_by_columns_and_serialised_by_rows(void **st)
{
    (void)st;
    static gains_entry_t e;
    memset(&e, 0, sizeof e);
    float Phi[GAINS_MAX_STATES * GAINS_MAX_STATES], L[GAINS_MAX_STATES * GAINS_N_OUT];
    for (int k = 0; k < GAINS_MAX_STATES * GAINS_MAX_STATES; k++) Phi[k] = (float)k + 0.5f;
    for (int k = 0; k < GAINS_MAX_STATES * GAINS_N_OUT; k++) L[k] = -(float)k - 0.25f;
    gains_entry_set_rows(&e, Phi, L);
    assert_true(e.PhiT[4 * GAINS_MAX_STATES + 1] == Phi[1 * GAINS_MAX_STATES + 4]); /* Phi_14 */
    assert_true(e.PhiT[1 * GAINS_MAX_STATES + 4] == Phi[4 * GAINS_MAX_STATES + 1]);
    assert_true(e.LT[1 * GAINS_MAX_STATES + 3] == L[3 * GAINS_N_OUT + 1]); /* L_31 */
    float P2[GAINS_MAX_STATES * GAINS_MAX_STATES], L2[GAINS_MAX_STATES * GAINS_N_OUT];
    gains_entry_get_rows(&e, P2, L2);
    assert_memory_equal(P2, Phi, sizeof Phi);
    assert_memory_equal(L2, L, sizeof L);
    static uint8_t buf[GAINS_ENTRY_WIRE_BYTES];
    assert_int_equal(gains_entry_serialize(&e, buf), GAINS_ENTRY_WIRE_BYTES);
    const size_t phi_at = 2 + 4 * 4, l_at = phi_at + 4 * (256 + 16);
    assert_memory_equal(buf + phi_at, Phi, sizeof Phi); /* little-endian host */
    assert_memory_equal(buf + l_at, L, sizeof L);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_finalized_entry_validates),
        cmocka_unit_test(test_phi_and_l_are_held_by_columns_and_serialised_by_rows),
        cmocka_unit_test(test_entry_faults_are_each_detected),
        cmocka_unit_test(test_schedule_must_be_ordered_and_non_overlapping),
        cmocka_unit_test(test_unstable_observer_loop_is_rejected),
        cmocka_unit_test(test_nan_or_inf_in_an_entry_is_refused_before_quantisation),
        cmocka_unit_test(test_observer_unstable_only_after_exact_arithmetic_is_rejected),
        cmocka_unit_test(test_find_uses_half_open_intervals),
        cmocka_unit_test(test_staged_set_swaps_only_on_commit_and_only_disarmed),
        cmocka_unit_test(test_incomplete_or_mixed_uploads_do_not_commit),
        cmocka_unit_test(test_save_then_load_restores_the_set),
        cmocka_unit_test(test_load_from_blank_storage_reports_no_valid_slot),
        cmocka_unit_test(test_newest_slot_wins_and_saves_alternate),
        cmocka_unit_test(test_power_loss_at_any_byte_of_a_save_keeps_a_valid_set),
        cmocka_unit_test(test_corrupt_newest_slot_falls_back_to_older),
        cmocka_unit_test(test_storage_errors_are_reported),
        cmocka_unit_test(test_crc32_matches_the_standard_check_value),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
