/*
 * test_seq.c - the sequence library (firmware/src/seq), with cmocka.
 *
 * The generated tables are checked here against an independent search (every
 * candidate polynomial of families 7-10 and 16 tested in C), the test
 * vectors of docs/conventions.md section 1, the periods, and every window of the default tape.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "plim/seq.h"
#include "seq_tables.h"

static plim_seq_t seq; /* about 5 KiB: keep it off the stack */

/* Step-by-step reference generator straight from the definition (docs/conventions.md section 1):
 * s[t+M] = XOR_{j<M} a_j s[t+j], a_j = coefficient of x^(M-j). */
static void reference_bits(unsigned m, uint32_t poly, uint8_t *out, uint32_t n)
{
    for (uint32_t t = 0; t < n; t++) {
        if (t < m) {
            out[t] = (t == 0u) ? 1u : 0u;
            continue;
        }
        uint8_t v = 0;
        for (uint32_t j = 0; j < m; j++)
            v ^= (uint8_t)(((poly >> (m - j)) & 1u) & out[t - m + j]);
        out[t] = v;
    }
}

static void expect_bits(unsigned m, uint32_t poly, const char *vec)
{
    assert_int_equal(plim_seq_init(&seq, m, poly), PLIM_OK);
    for (uint32_t i = 0; vec[i] != '\0'; i++)
        assert_int_equal(plim_seq_bit(&seq, i), vec[i] - '0');
}

static void test_conventions_vectors(void **state)
{
    (void)state;
    uint32_t p;
    assert_int_equal(plim_seq_poly(7, 0, &p), PLIM_OK);
    assert_int_equal(p, 0x83);
    expect_bits(7, p, "1000000111111101010100110011");
    assert_int_equal(plim_seq_poly(16, 0, &p), PLIM_OK);
    assert_int_equal(p, 0x1002D);
    expect_bits(16, p, "100000000000000010111101000010110101101000011111");
}

static void test_family_sizes(void **state)
{
    (void)state;
    assert_int_equal(plim_seq_family_size(7), 18);
    assert_int_equal(plim_seq_family_size(8), 16);
    assert_int_equal(plim_seq_family_size(9), 48);
    assert_int_equal(plim_seq_family_size(10), 60);
    assert_int_equal(plim_seq_family_size(16), 2048);
    /* every other degree: phi(2^M-1)/M by trial division here */
    for (unsigned m = PLIM_SEQ_MIN_DEGREE; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        uint32_t n = (1u << m) - 1u, x = n, phi = n;
        for (uint32_t d = 2; d * d <= x; d++) {
            if (x % d == 0u) {
                phi = phi / d * (d - 1u);
                while (x % d == 0u)
                    x /= d;
            }
        }
        if (x > 1u)
            phi = phi / x * (x - 1u);
        assert_int_equal(plim_seq_family_size(m), phi / m);
    }
    assert_int_equal(plim_seq_family_size(6), 0);
    assert_int_equal(plim_seq_family_size(25), 0);
}

/* Families 7-10 and 16: the shipped table is exactly the set of candidates
 * that pass the C primitivity test, in ascending order. */
static void test_full_tables_match_search(void **state)
{
    (void)state;
    static const unsigned full[] = {7, 8, 9, 10, 16};
    for (size_t f = 0; f < sizeof full / sizeof full[0]; f++) {
        unsigned m = full[f];
        uint32_t id = 0;
        for (uint32_t poly = (1u << m) + 1u; poly < (2u << m); poly += 2u) {
            int prim = plim_seq_is_primitive(m, poly);
            assert_true(prim == 0 || prim == 1);
            if (prim) {
                uint32_t shipped;
                assert_int_equal(plim_seq_poly(m, id, &shipped), PLIM_OK);
                assert_int_equal(shipped, poly);
                id++;
            }
        }
        assert_int_equal(id, plim_seq_family_size(m));
        assert_int_equal(plim_seq_shipped_ids(m), id);
    }
}

/* ID 0 of every other degree is the smallest primitive polynomial. */
static void test_default_ids_are_smallest(void **state)
{
    (void)state;
    for (unsigned m = 11; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        if (m == 16)
            continue;
        uint32_t p0;
        assert_int_equal(plim_seq_poly(m, 0, &p0), PLIM_OK);
        assert_int_equal(plim_seq_is_primitive(m, p0), 1);
        for (uint32_t poly = (1u << m) + 1u; poly < p0; poly += 2u)
            assert_int_equal(plim_seq_is_primitive(m, poly), 0);
        assert_int_equal(plim_seq_shipped_ids(m), 1);
    }
}

/* Families 7-10: every ID has period exactly 2^M-1 and the jump-ahead bit
 * equals the recurrence of docs/conventions.md section 1 over two periods. */
static void test_periods_and_jump_ahead(void **state)
{
    (void)state;
    static uint8_t ref[2u * 1023u];
    for (unsigned m = 7; m <= 10; m++) {
        uint32_t n = (1u << m) - 1u;
        for (uint32_t id = 0; id < plim_seq_family_size(m); id++) {
            uint32_t poly;
            assert_int_equal(plim_seq_poly(m, id, &poly), PLIM_OK);
            reference_bits(m, poly, ref, 2u * n);
            assert_int_equal(plim_seq_init(&seq, m, poly), PLIM_OK);
            uint32_t w0, w;
            assert_int_equal(plim_seq_state(&seq, 0, &w0), PLIM_OK);
            w = w0;
            for (uint32_t k = 0; k < n; k++) {
                assert_int_equal(plim_seq_bit(&seq, k), ref[k]);
                assert_int_equal(ref[k + n], ref[k]);
                if (k > 0u)
                    assert_int_not_equal(w, w0); /* no shorter period */
                uint32_t loc;
                assert_int_equal(plim_seq_locate(&seq, w, PLIM_DIR_FORWARD, &loc), PLIM_OK);
                assert_int_equal(loc, k);
                uint32_t next = plim_seq_step(&seq, w);
                assert_int_equal(plim_seq_step_back(&seq, next), w);
                w = next;
            }
            assert_int_equal(w, w0);
        }
    }
}

static uint32_t reverse_window(const plim_seq_t *s, uint32_t k)
{
    /* bit j = s[k-j] */
    uint32_t w = 0;
    for (uint32_t j = 0; j < s->degree; j++) {
        uint32_t i = (k + s->period - j) % s->period;
        w |= (uint32_t)plim_seq_bit(s, i) << j;
    }
    return w;
}

/* All 65,535 windows of the default tape, forward and reversed, locate to
 * their own index, by the table and by the discrete log alike. */
static void test_default_tape_every_window(void **state)
{
    (void)state;
    assert_int_equal(plim_seq_init_id(&seq, 16, 0), PLIM_OK);
    assert_non_null(seq.table);
    uint32_t w;
    assert_int_equal(plim_seq_state(&seq, 0, &w), PLIM_OK);
    for (uint32_t k = 0; k < seq.period; k++) {
        uint32_t a, b;
        assert_int_equal(plim_seq_locate(&seq, w, PLIM_DIR_FORWARD, &a), PLIM_OK);
        assert_int_equal(plim_seq_locate_dlog(&seq, w, PLIM_DIR_FORWARD, &b), PLIM_OK);
        assert_int_equal(a, k);
        assert_int_equal(b, k);
        /* reversed: the same 16 bits read from the top, window ends at k+15 */
        uint32_t r = 0;
        for (uint32_t j = 0; j < 16u; j++)
            r |= ((w >> j) & 1u) << (15u - j);
        assert_int_equal(plim_seq_locate(&seq, r, PLIM_DIR_REVERSE, &a), PLIM_OK);
        assert_int_equal(plim_seq_locate_dlog(&seq, r, PLIM_DIR_REVERSE, &b), PLIM_OK);
        assert_int_equal(a, (k + 15u) % seq.period);
        assert_int_equal(b, a);
        w = plim_seq_step(&seq, w);
    }
    assert_int_equal(plim_seq16_table[0], 0xFFFF);
}

/* Other IDs of family 16 (no table): windows at spread indices locate. */
static void test_family16_other_ids(void **state)
{
    (void)state;
    for (uint32_t id = 1; id < 2048u; id += 97u) {
        assert_int_equal(plim_seq_init_id(&seq, 16, id), PLIM_OK);
        assert_null(seq.table);
        for (uint32_t k = 0; k < seq.period; k += 4099u) {
            uint32_t w, loc;
            assert_int_equal(plim_seq_state(&seq, k, &w), PLIM_OK);
            assert_int_equal(plim_seq_locate(&seq, w, PLIM_DIR_FORWARD, &loc), PLIM_OK);
            assert_int_equal(loc, k);
        }
    }
}

/* xorshift32: reproducible pseudo-random indices */
static uint32_t rng = 2463534242u;
static uint32_t next_rand(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}

/* Degrees 11-24: random indices; jump-ahead agrees with stepping from
 * another jump, windows locate forward and reverse. */
static void test_long_families_random(void **state)
{
    (void)state;
    for (unsigned m = 11; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        assert_int_equal(plim_seq_init_id(&seq, m, 0), PLIM_OK);
        for (int trial = 0; trial < 200; trial++) {
            uint32_t k = next_rand() % seq.period, w, loc;
            assert_int_equal(plim_seq_state(&seq, k, &w), PLIM_OK);
            assert_int_equal(plim_seq_locate(&seq, w, PLIM_DIR_FORWARD, &loc), PLIM_OK);
            assert_int_equal(loc, k);
            uint32_t r = reverse_window(&seq, k);
            assert_int_equal(plim_seq_locate(&seq, r, PLIM_DIR_REVERSE, &loc), PLIM_OK);
            assert_int_equal(loc, k);
            /* 40 bits from k by stepping == 40 jumps */
            uint32_t out[2];
            assert_int_equal(plim_seq_window(&seq, k, 40, out, 2), PLIM_OK);
            for (uint32_t j = 0; j < 40u; j++)
                assert_int_equal((out[j >> 5] >> (j & 31u)) & 1u,
                                 (uint32_t)plim_seq_bit(&seq, (k + j) % seq.period));
            assert_int_equal(out[1] >> 8, 0);
        }
    }
}

static void test_window_writes_nothing_past_end(void **state)
{
    (void)state;
    uint32_t buf[4] = {0xDEADBEEFu, 0xDEADBEEFu, 0xDEADBEEFu, 0xDEADBEEFu};
    assert_int_equal(plim_seq_init_id(&seq, 16, 0), PLIM_OK);
    assert_int_equal(plim_seq_window(&seq, 65530u, 33, buf, 2), PLIM_OK); /* wraps */
    assert_int_equal(buf[2], 0xDEADBEEFu);
    assert_int_equal(buf[1] >> 1, 0);
    for (uint32_t j = 0; j < 33u; j++)
        assert_int_equal((buf[j >> 5] >> (j & 31u)) & 1u,
                         (uint32_t)plim_seq_bit(&seq, (65530u + j) % 65535u));
    assert_int_equal(plim_seq_window(&seq, 0, 65, buf, 2), PLIM_E_COUNT);
    assert_int_equal(buf[2], 0xDEADBEEFu);
}

/* The build-time constant equals what plim_seq_init writes (the parts of
 * the arrays in use: the rest is not part of the state). */
static void test_default_constant_matches_init(void **state)
{
    (void)state;
    assert_int_equal(plim_seq_init_id(&seq, 16, 0), PLIM_OK);
    const plim_seq_t *d = &plim_seq_default;
    assert_int_equal(d->degree, seq.degree);
    assert_int_equal(d->poly, seq.poly);
    assert_int_equal(d->period, seq.period);
    assert_int_equal(d->recip, seq.recip);
    assert_int_equal(d->taps, seq.taps);
    assert_true(d->head == seq.head);
    assert_memory_equal(d->inv, seq.inv, seq.degree * sizeof seq.inv[0]);
    assert_ptr_equal(d->table, plim_seq16_table);
    assert_int_equal(d->nfactors, seq.nfactors);
    assert_memory_equal(d->factor, seq.factor, seq.nfactors * sizeof seq.factor[0]);
    /* baby steps in use (the rest of the array is not part of the state) */
    const plim_seq_factor_t *last = &seq.factor[seq.nfactors - 1u];
    size_t used = (size_t)last->off + last->step;
    assert_memory_equal(d->bs_val, seq.bs_val, used * sizeof seq.bs_val[0]);
    assert_memory_equal(d->bs_idx, seq.bs_idx, used * sizeof seq.bs_idx[0]);
    uint32_t k;
    assert_int_equal(plim_seq_locate_dlog(d, 0x1234u, PLIM_DIR_FORWARD, &k), PLIM_OK);
    uint32_t w;
    assert_int_equal(plim_seq_state(d, k, &w), PLIM_OK);
    assert_int_equal(w, 0x1234u);
}

static void test_bad_inputs_named_errors(void **state)
{
    (void)state;
    uint32_t p, k, w;
    assert_int_equal(plim_seq_poly(6, 0, &p), PLIM_E_DEGREE);
    assert_int_equal(plim_seq_poly(25, 0, &p), PLIM_E_DEGREE);
    assert_int_equal(plim_seq_poly(7, 18, &p), PLIM_E_ID);
    assert_int_equal(plim_seq_poly(16, 2048, &p), PLIM_E_ID);
    assert_int_equal(plim_seq_poly(17, 1, &p), PLIM_E_NOT_SHIPPED);
    assert_int_equal(plim_seq_poly(7, 0, NULL), PLIM_E_NULL);
    assert_int_equal(plim_seq_init(NULL, 16, 0x1002D), PLIM_E_NULL);
    assert_int_equal(plim_seq_init(&seq, 5, 0x25), PLIM_E_DEGREE);
    assert_int_equal(plim_seq_init(&seq, 16, 0x10001), PLIM_E_POLY); /* x^16+1 */
    assert_int_equal(plim_seq_init(&seq, 16, 0x1002C), PLIM_E_POLY); /* even */
    assert_int_equal(plim_seq_init(&seq, 16, 0x83), PLIM_E_POLY);    /* degree 7 */
    assert_int_equal(plim_seq_init(&seq, 8, 0x11B), PLIM_E_POLY);    /* irreducible, not primitive */
    assert_int_equal(plim_seq_is_primitive(30, 3), PLIM_E_DEGREE);
    assert_int_equal(plim_seq_init_id(&seq, 16, 0), PLIM_OK);
    assert_int_equal(plim_seq_bit(&seq, 65535u), PLIM_E_INDEX);
    assert_int_equal(plim_seq_bit(NULL, 0), PLIM_E_NULL);
    assert_int_equal(plim_seq_state(&seq, 70000u, &w), PLIM_E_INDEX);
    assert_int_equal(plim_seq_state(&seq, 0, NULL), PLIM_E_NULL);
    assert_int_equal(plim_seq_locate(&seq, 0, PLIM_DIR_FORWARD, &k), PLIM_E_WINDOW);
    assert_int_equal(plim_seq_locate(&seq, 0x10000u, PLIM_DIR_FORWARD, &k), PLIM_E_WINDOW);
    assert_int_equal(plim_seq_locate_dlog(&seq, 0, PLIM_DIR_REVERSE, &k), PLIM_E_WINDOW);
    assert_int_equal(plim_seq_locate(&seq, 1, PLIM_DIR_FORWARD, NULL), PLIM_E_NULL);
    assert_int_equal(plim_seq_window(&seq, 0, 8, NULL, 1), PLIM_E_NULL);
    assert_int_equal(plim_seq_window(&seq, 65535u, 8, &w, 1), PLIM_E_INDEX);
    assert_string_equal(plim_strerror(PLIM_E_DEGREE), "degree outside 7..24");
    assert_string_equal(plim_strerror(12345), "unknown error");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_conventions_vectors),
        cmocka_unit_test(test_family_sizes),
        cmocka_unit_test(test_full_tables_match_search),
        cmocka_unit_test(test_default_ids_are_smallest),
        cmocka_unit_test(test_periods_and_jump_ahead),
        cmocka_unit_test(test_default_tape_every_window),
        cmocka_unit_test(test_family16_other_ids),
        cmocka_unit_test(test_long_families_random),
        cmocka_unit_test(test_window_writes_nothing_past_end),
        cmocka_unit_test(test_default_constant_matches_init),
        cmocka_unit_test(test_bad_inputs_named_errors),
    };
    return cmocka_run_group_tests_name("seq", tests, NULL, NULL);
}
