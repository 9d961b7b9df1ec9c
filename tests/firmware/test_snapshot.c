/*
 * test_snapshot.c - diagnostics over the bus, device side: the detector's
 * view behind a result (plim_det_run_view()) and the snapshot block
 * (firmware/device/snapshot.c), with cmocka.
 *
 *  - the view's result is plim_det_run()'s, bit for bit; its cells are the
 *    bits drawn (a cell's value, the tape's bit at the decoded offset), its
 *    offset and grid give the reading's position, flipped bits are errors;
 *  - the view keeps to the caller's capacities;
 *  - the block: no snapshot, a request through plim_sensor_write() (the
 *    sensor's write rules: refused while locked, and then nothing changes),
 *    plim_snapshot_due() once per request, the store, the header's state,
 *    sequence and sections as docs/registers.md says, reads outside the
 *    block refused (exception 02);
 *  - a profile longer than the block holds is decimated (means);
 *  - the thumbnail: the step that fits, block means scaled to 0..255.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <math.h>

#include <cmocka.h>

#include "plim/seq.h"
#include "sensor.h"
#include "snapshot.h"

#define N 1024u
#define PPB 6.0
#define P0 20000.25 /* tape coordinate under the reference point, bits */

static plim_seq_t seq16;
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u + 8u];
static uint16_t prof[PLIM_DET_MAX_SAMPLES];
static int32_t edge_q16[PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES)];
static uint8_t edge_flags[PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES)];
static int32_t cell_q16[PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 1u];
static uint8_t cell_flags[PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES)];
static uint16_t block[PLIM_SNAP_FULL_REGS];

static int setup(void **state)
{
    (void)state;
    return plim_seq_init_id(&seq16, 16, 0) == PLIM_OK ? 0 : -1;
}

/* The tape's bit k, with bits [flip_lo, flip_hi) inverted (printed wrong). */
static int flip_lo = -1, flip_hi = -1;
static int tape_bit(uint32_t k)
{
    const int b = plim_seq_bit(&seq16, k);
    return (int)k >= flip_lo && (int)k < flip_hi ? !b : b;
}

/* n samples, tape coordinate p (bits) under the reference point n/2,
 * forward, ppb px per bit; each sample the mean of 16 points. */
static void draw(double p, double ppb, uint32_t n)
{
    uint32_t noise = 777u;
    for (uint32_t i = 0; i < n; i++) {
        double acc = 0.0;
        for (int k = 0; k < 16; k++) {
            const double x = p + ((double)i + (k + 0.5) / 16.0 - (double)n / 2.0) / ppb;
            acc += tape_bit((uint32_t)floor(x)) ? 9000.0 : 52000.0;
        }
        noise = noise * 1103515245u + 12345u;
        prof[i] = (uint16_t)(acc / 16.0 + (double)((noise >> 16) & 0x1FFu) - 256.0);
    }
}

static plim_det_view_t view_of(uint32_t max_edges, uint32_t max_cells)
{
    plim_det_view_t v;
    memset(&v, 0, sizeof v);
    v.edge_q16 = edge_q16;
    v.edge_flags = edge_flags;
    v.max_edges = max_edges;
    v.cell_q16 = cell_q16;
    v.cell_flags = cell_flags;
    v.max_cells = max_cells;
    return v;
}

static void det_config(plim_det_config_t *cfg)
{
    plim_det_config_default(cfg, &seq16);
}

/* ------------------------------------------------------------ the view */

static void test_view_is_the_result(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    det_config(&cfg);
    draw(P0, PPB, N);
    plim_det_result_t a, b;
    memset(&a, 0, sizeof a);
    memset(&b, 0, sizeof b);
    assert_int_equal(plim_det_run(&cfg, prof, N, work, sizeof work, &a), PLIM_OK);
    plim_det_view_t v = view_of(PLIM_DET_MAX_EDGES(N), PLIM_DET_MAX_CELLS(N));
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, N, work, sizeof work, &b, &v), PLIM_OK);
    assert_memory_equal(&a, &b, sizeof a);
    assert_true(a.valid);
    assert_int_equal(v.cells, a.bits);
    assert_true(v.decoded);
    assert_int_equal(v.reverse, 0);
    assert_true(v.edges >= a.edges);
    /* the offset and the grid give the reading: T = K + (G_ref - gfirst) */
    const int64_t t = (int64_t)v.k_first * 65536 + v.g_ref_q16 - (int64_t)v.gfirst * 65536;
    assert_int_equal(t, a.position_q16);
    /* every cell is the tape's bit there, one pixel-per-bit wide, in order */
    for (uint32_t j = 0; j < v.cells; j++) {
        const int want = tape_bit(v.k_first + j);
        assert_int_equal(cell_flags[j] & PLIM_DET_CELL_BLACK, (unsigned)want);
        assert_int_equal((cell_flags[j] & PLIM_DET_CELL_EXPECT) != 0, want);
        assert_int_equal(cell_flags[j] & PLIM_DET_CELL_ERROR, 0);
        const double w = (double)(cell_q16[j + 1] - cell_q16[j]) / 65536.0;
        assert_true(fabs(w - PPB) < 0.05);
        /* the cell's left boundary where the drawing put bit k_first + j */
        const double x = (double)cell_q16[j] / 65536.0;
        const double bit = P0 + (x - N / 2.0) / PPB;
        assert_true(fabs(bit - (double)(v.k_first + j)) < 0.05);
    }
    /* transitions lie on cell boundaries, in order, rising where a black
     * cell is followed by a white one */
    for (uint32_t e = 0; e < v.edges; e++) {
        if (e > 0u)
            assert_true(edge_q16[e] > edge_q16[e - 1u]);
        const double x = (double)edge_q16[e] / 65536.0;
        const double g = P0 + (x - N / 2.0) / PPB;
        const double gi = floor(g + 0.5);
        assert_true(fabs(g - gi) < 0.15);
        if (!(edge_flags[e] & PLIM_DET_EDGE_DROPPED)) {
            const int left = tape_bit((uint32_t)gi - 1u), right = tape_bit((uint32_t)gi);
            assert_int_not_equal(left, right);
            assert_int_equal((edge_flags[e] & PLIM_DET_EDGE_RISING) != 0, left == 1);
        }
    }
}

static void test_view_errors(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    det_config(&cfg);
    /* three bits printed wrong, right of the reference point */
    flip_lo = (int)P0 + 20;
    flip_hi = flip_lo + 3;
    draw(P0, PPB, N);
    plim_det_result_t r;
    plim_det_view_t v = view_of(PLIM_DET_MAX_EDGES(N), PLIM_DET_MAX_CELLS(N));
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, N, work, sizeof work, &r, &v), PLIM_OK);
    flip_lo = flip_hi = -1;
    assert_true(r.valid);
    assert_true(v.decoded);
    uint32_t errors = 0;
    for (uint32_t j = 0; j < v.cells; j++) {
        const uint32_t k = v.k_first + j;
        const int flipped = (int)k >= (int)P0 + 20 && (int)k < (int)P0 + 23;
        const int err = (cell_flags[j] & PLIM_DET_CELL_ERROR) != 0;
        if (!(cell_flags[j] & PLIM_DET_CELL_ERASED))
            assert_int_equal(err, flipped);
        assert_int_equal((cell_flags[j] & PLIM_DET_CELL_EXPECT) != 0, plim_seq_bit(&seq16, k));
        errors += (uint32_t)err;
    }
    assert_true(errors >= 1u);
    assert_true(errors <= r.errors);
}

static void test_view_capacity(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    det_config(&cfg);
    draw(P0, PPB, N);
    plim_det_result_t r;
    edge_q16[10] = -1;
    cell_flags[20] = 0xEE;
    cell_q16[21] = -1;
    plim_det_view_t v = view_of(10, 20);
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, N, work, sizeof work, &r, &v), PLIM_OK);
    assert_true(r.valid);
    assert_int_equal(v.edges, 10);
    assert_int_equal(v.cells, 20);
    assert_int_equal(edge_q16[10], -1);   /* nothing past the capacities */
    assert_int_equal(cell_flags[20], 0xEE);
    assert_int_equal(cell_q16[21], -1);
    assert_true(cell_q16[20] > cell_q16[19]); /* the last cell's end */
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, N, work, sizeof work, &r, NULL),
                     PLIM_E_NULL);
    /* a flat profile: no edges, no cells */
    for (uint32_t i = 0; i < N; i++)
        prof[i] = 30000;
    v = view_of(PLIM_DET_MAX_EDGES(N), PLIM_DET_MAX_CELLS(N));
    v.edges = v.cells = 99;
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, N, work, sizeof work, &r, &v), PLIM_E_FLAT);
    assert_int_equal(v.edges, 0);
    assert_int_equal(v.cells, 0);
    assert_int_equal(v.decoded, 0);
}

/* ------------------------------------------------------------ the block */

static int locks, unlocks;
static uint64_t fake_now = 1000000000u;
static void p_lock(void *arg)
{
    (void)arg;
    assert_int_equal(locks, unlocks); /* never taken twice */
    locks++;
}
static void p_unlock(void *arg)
{
    (void)arg;
    unlocks++;
    assert_int_equal(locks, unlocks);
}
static uint64_t p_now(void *arg)
{
    (void)arg;
    return fake_now;
}
static const plim_sensor_port_t port = {p_lock, p_unlock, p_now, NULL, NULL};
static plim_sensor_t sensor;

static uint32_t u32at(const uint16_t *h, uint16_t reg)
{
    return (uint32_t)h[reg - PLIM_SNAP_BASE] << 16 | h[reg - PLIM_SNAP_BASE + 1u];
}

static void header(plim_snapshot_t *sn, uint16_t *h)
{
    assert_int_equal(plim_snapshot_read(sn, &sensor, PLIM_SNAP_BASE, PLIM_SNAP_HEADER, h), 0);
}

static int command(uint16_t value)
{
    char err[160];
    return plim_sensor_write(&sensor, PLIM_REG_COMMAND, 1, &value, err, sizeof err);
}

static void freeze(plim_snapshot_t *sn, const plim_reading_t *rd, uint32_t n,
                   plim_det_result_t *vr, plim_det_view_t *v)
{
    plim_det_config_t cfg;
    det_config(&cfg);
    *v = view_of(PLIM_DET_MAX_EDGES(n), PLIM_DET_MAX_CELLS(n));
    assert_int_equal(plim_det_run_view(&cfg, NULL, prof, n, work, sizeof work, vr, v), PLIM_OK);
    plim_snap_frame_t f;
    memset(&f, 0, sizeof f);
    f.reading = rd;
    f.profile = prof;
    f.n = n;
    f.view_res = vr;
    f.view = v;
    f.frame_w = n;
    f.frame_h = 1;
    plim_snapshot_store(sn, &sensor, &f);
}

static void test_block(void **state)
{
    (void)state;
    plim_sensor_init(&sensor, &port);
    plim_snapshot_t sn;
    assert_int_equal(plim_snapshot_init(&sn, block, sizeof block / sizeof block[0],
                                        PLIM_DET_MAX_SAMPLES, PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES),
                                        PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES),
                                        PLIM_SNAP_THUMB_W * PLIM_SNAP_THUMB_H), 0);
    uint16_t h[PLIM_SNAP_HEADER];
    header(&sn, h);
#define HV(reg) h[(reg) - PLIM_SNAP_BASE]
    assert_int_equal(HV(PLIM_REG_SNAP_LAYOUT), PLIM_SNAP_LAYOUT);
    assert_int_equal(HV(PLIM_REG_SNAP_STATE), PLIM_SNAP_STATE_NONE);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_SEQ), 0);
    assert_int_equal(HV(PLIM_REG_SNAP_BLOCK_REGS), PLIM_SNAP_FULL_REGS);
    assert_int_equal(HV(PLIM_REG_SNAP_PROFILE_ADDR), PLIM_SNAP_BASE + PLIM_SNAP_HEADER);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 0);

    /* a request: pending until the next frame is stored */
    assert_int_equal(command(PLIM_COMMAND_SNAPSHOT), 0);
    header(&sn, h);
    assert_int_equal(HV(PLIM_REG_SNAP_STATE), PLIM_SNAP_STATE_PENDING);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_REQUESTS), 1);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 1);
    draw(P0, PPB, N);
    plim_reading_t rd;
    memset(&rd, 0, sizeof rd);
    rd.seq = 0x123456789ull;
    rd.t_us = 0x0102030405ull;
    rd.valid = 1;
    rd.tracking = 1;
    rd.position_q16 = (int64_t)(P0 * 65536.0);
    rd.position_nm = (int64_t)(P0 * 1e6);
    rd.sigma_nm = 1234;
    plim_det_result_t vr;
    plim_det_view_t v;
    freeze(&sn, &rd, N, &vr, &v);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 0); /* answered */
    header(&sn, h);
    assert_int_equal(HV(PLIM_REG_SNAP_STATE), PLIM_SNAP_STATE_READY);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_SEQ), 1);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_FRAME), 0x23456789u);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_TIMESTAMP + 2u), 0x02030405u);
    assert_int_equal(HV(PLIM_REG_SNAP_TIMESTAMP + 1u), 0x0001u);
    const uint16_t fl = HV(PLIM_REG_SNAP_FLAGS);
    assert_true(fl & PLIM_SNAP_FLAGS_VALID);
    assert_true(fl & PLIM_SNAP_FLAGS_TRACKING);
    assert_true(fl & PLIM_SNAP_FLAGS_DECODED);
    assert_false(fl & (PLIM_SNAP_FLAGS_FRAME | PLIM_SNAP_FLAGS_TRUNCATED | PLIM_SNAP_FLAGS_REVERSE));
    assert_int_equal(u32at(h, PLIM_REG_SNAP_SIGMA_NM), 1234);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_POSITION_NM + 2u), (uint32_t)rd.position_nm);
    assert_int_equal(HV(PLIM_REG_SNAP_N), N);
    assert_int_equal(HV(PLIM_REG_SNAP_DECIMATION), 1);
    assert_int_equal(HV(PLIM_REG_SNAP_PROFILE_LEN), N);
    assert_int_equal(HV(PLIM_REG_SNAP_EDGES_COUNT), v.edges);
    assert_int_equal(HV(PLIM_REG_SNAP_CELLS_COUNT), v.cells);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_K_FIRST), v.k_first);
    assert_int_equal((int16_t)HV(PLIM_REG_SNAP_GFIRST), v.gfirst);
    assert_int_equal((int32_t)u32at(h, PLIM_REG_SNAP_G_REF_Q16), v.g_ref_q16);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_PPB_Q16), vr.ppb_q16);
    assert_int_equal((int32_t)u32at(h, PLIM_REG_SNAP_FALSE_LOG2_Q16), vr.false_log2_q16);
    assert_int_equal(HV(PLIM_REG_SNAP_BITS), vr.bits);
    assert_int_equal(HV(PLIM_REG_SNAP_VIEW_STATUS), PLIM_DET_OK);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_CELLS_END), (uint32_t)cell_q16[v.cells]);
    assert_int_equal(HV(PLIM_REG_SNAP_THUMB_W), 0);

    /* the sections, read in requests of 125 as a master does */
    const uint16_t pa = HV(PLIM_REG_SNAP_PROFILE_ADDR), ea = HV(PLIM_REG_SNAP_EDGES_ADDR),
                   ca = HV(PLIM_REG_SNAP_CELLS_ADDR);
    uint16_t got[125];
    for (uint32_t i = 0; i < N; i += 125u) {
        const uint16_t q = (uint16_t)(N - i < 125u ? N - i : 125u);
        assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(pa + i), q, got), 0);
        assert_memory_equal(got, &prof[i], q * sizeof got[0]);
    }
    for (uint32_t e = 0; e < v.edges; e++) {
        assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(ea + 3u * e), 3, got), 0);
        assert_int_equal((uint32_t)got[0] << 16 | got[1], (uint32_t)edge_q16[e]);
        assert_int_equal(got[2], edge_flags[e]);
    }
    for (uint32_t j = 0; j < v.cells; j++) {
        assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(ca + 3u * j), 3, got), 0);
        assert_int_equal((uint32_t)got[0] << 16 | got[1], (uint32_t)cell_q16[j]);
        assert_int_equal(got[2], cell_flags[j]);
    }
    /* outside the block: exception 02 */
    const uint32_t end = PLIM_SNAP_BASE + PLIM_SNAP_FULL_REGS;
    assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(end - 2u), 2, got), 0);
    assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(end - 2u), 3, got), 2);
    assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)end, 1, got), 2);
    assert_int_equal(plim_snapshot_read(&sn, &sensor, PLIM_SNAP_BASE - 1u, 2, got), 2);
    assert_int_equal(plim_snapshot_read(&sn, &sensor, PLIM_SNAP_BASE, 0, got), 2);
    assert_false(plim_snapshot_holds(&sn, PLIM_SNAP_BASE - 1u));
    assert_true(plim_snapshot_holds(&sn, end - 1u));
    assert_false(plim_snapshot_holds(&sn, end));

    /* write protection: locked, the request is refused and changes nothing */
    assert_int_equal(plim_sensor_set(&sensor, "write_lock", PLIM_WRITE_LOCK_ON, (char[80]){0}, 80), 0);
    assert_int_equal(command(PLIM_COMMAND_LOCK), 0);
    uint16_t before[PLIM_SNAP_HEADER];
    header(&sn, before);
    assert_int_equal(command(PLIM_COMMAND_SNAPSHOT), 1);
    header(&sn, h);
    assert_memory_equal(before, h, sizeof h);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 0);
    /* unlocked, a second snapshot: a new seq, the new frame's values */
    assert_int_equal(command(PLIM_COMMAND_UNLOCK), 0);
    assert_int_equal(command(PLIM_COMMAND_SNAPSHOT), 0);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 1);
    rd.seq = 7;
    rd.valid = 0;
    rd.status = PLIM_DET_FEW_BITS;
    freeze(&sn, &rd, N, &vr, &v);
    header(&sn, h);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_SEQ), 2);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_REQUESTS), 2);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_FRAME), 7);
    assert_int_equal(HV(PLIM_REG_SNAP_ERROR_CODE), PLIM_DET_FEW_BITS);
    assert_false(HV(PLIM_REG_SNAP_FLAGS) & PLIM_SNAP_FLAGS_VALID);
    assert_int_equal(u32at(h, PLIM_REG_SNAP_POSITION_NM + 2u), 0);
    /* --read-only: refused too */
    sensor.read_only = 1;
    assert_int_equal(command(PLIM_COMMAND_SNAPSHOT), 1);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 0);
    sensor.read_only = 0;
    assert_int_equal(locks, unlocks);
#undef HV
}

static void test_init_sizes(void **state)
{
    (void)state;
    plim_snapshot_t sn;
    const size_t need = PLIM_SNAP_REGS(100, 10, 20, 0);
    assert_int_equal(need, PLIM_SNAP_HEADER + 100u + 30u + 60u);
    assert_int_equal(plim_snapshot_init(&sn, block, need - 1u, 100, 10, 20, 0), -1);
    assert_int_equal(plim_snapshot_init(&sn, block, need, 100, 10, 20, 0), 0);
    assert_int_equal(sn.size, need);
    assert_int_equal(plim_snapshot_init(&sn, block, need, 0, 10, 20, 0), -1);
    assert_int_equal(plim_snapshot_init(NULL, block, need, 100, 10, 20, 0), -1);
    /* the block must end below address 65536 */
    assert_int_equal(plim_snapshot_init(&sn, block, 70000, 65535, 65535, 0, 0), -1);
}

static void test_decimation_and_truncation(void **state)
{
    (void)state;
    plim_sensor_init(&sensor, &port);
    plim_snapshot_t sn;
    /* room for 1000 samples, 50 edges, 100 cells: a 4096 profile at 1/5 */
    const size_t size = PLIM_SNAP_REGS(1000, 50, 100, 0);
    assert_int_equal(plim_snapshot_init(&sn, block, size, 1000, 50, 100, 0), 0);
    assert_int_equal(command(PLIM_COMMAND_SNAPSHOT), 0);
    assert_int_equal(plim_snapshot_due(&sn, &sensor), 1);
    draw(P0, 5.0, 4096);
    plim_reading_t rd;
    memset(&rd, 0, sizeof rd);
    plim_det_result_t vr;
    plim_det_view_t v;
    freeze(&sn, &rd, 4096, &vr, &v);
    uint16_t h[PLIM_SNAP_HEADER];
    header(&sn, h);
    const uint16_t *hv = h - PLIM_SNAP_BASE;
    assert_int_equal(hv[PLIM_REG_SNAP_N], 4096);
    assert_int_equal(hv[PLIM_REG_SNAP_DECIMATION], 5);
    assert_int_equal(hv[PLIM_REG_SNAP_PROFILE_LEN], 820); /* ceil(4096 / 5) */
    assert_int_equal(hv[PLIM_REG_SNAP_EDGES_COUNT], 50);
    assert_int_equal(hv[PLIM_REG_SNAP_CELLS_COUNT], 100);
    assert_true(hv[PLIM_REG_SNAP_FLAGS] & PLIM_SNAP_FLAGS_TRUNCATED);
    uint16_t got[125];
    const uint16_t pa = hv[PLIM_REG_SNAP_PROFILE_ADDR];
    for (uint32_t i = 0; i < 820u; i += 125u) {
        const uint16_t q = (uint16_t)(820u - i < 125u ? 820u - i : 125u);
        assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(pa + i), q, got), 0);
        for (uint32_t k = 0; k < q; k++) {
            const uint32_t s0 = (i + k) * 5u;
            uint32_t sum = 0, c = 0;
            for (uint32_t j = s0; j < s0 + 5u && j < 4096u; j++, c++)
                sum += prof[j];
            assert_int_equal(got[k], (sum + c / 2u) / c);
        }
    }
    /* the cells' end is the last cell kept's */
    assert_int_equal(u32at(h, PLIM_REG_SNAP_CELLS_END), (uint32_t)cell_q16[100]);
    /* the block's last address */
    assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(PLIM_SNAP_BASE + size - 1u), 1, got), 0);
    assert_int_equal(plim_snapshot_read(&sn, &sensor, (uint16_t)(PLIM_SNAP_BASE + size), 1, got), 2);
}

static void test_thumbnail(void **state)
{
    (void)state;
    static uint16_t frame[100][300];
    for (uint32_t y = 0; y < 100u; y++)
        for (uint32_t x = 0; x < 300u; x++)
            frame[y][x] = (uint16_t)(x * 10u + y); /* largest: 2990 + 99 */
    static uint8_t out[PLIM_SNAP_THUMB_W * PLIM_SNAP_THUMB_H];
    uint32_t tw = 0, th = 0, step = 0;
    assert_int_equal(plim_snapshot_thumbnail(frame, 2, 300, 100, sizeof frame[0], 128, 64, out,
                                             &tw, &th, &step), 0);
    assert_int_equal(step, 3); /* 300 / 2 = 150 > 128 */
    assert_int_equal(tw, 100);
    assert_int_equal(th, 33);
    for (uint32_t ty = 0; ty < th; ty++)
        for (uint32_t tx = 0; tx < tw; tx++) {
            /* mean of the 3x3 block: x * 10 + y at its centre */
            const double mean = (double)(tx * 3u + 1u) * 10.0 + (double)(ty * 3u + 1u);
            const double want = mean * 255.0 / 3089.0;
            assert_true(fabs((double)out[ty * tw + tx] - want) <= 0.51);
        }
    /* 8-bit, already small: step 1, the pixels themselves */
    static uint8_t f8[10][20];
    for (uint32_t y = 0; y < 10u; y++)
        for (uint32_t x = 0; x < 20u; x++)
            f8[y][x] = (uint8_t)(x + 20u * y);
    assert_int_equal(plim_snapshot_thumbnail(f8, 1, 20, 10, 20, 128, 64, out, &tw, &th, &step), 0);
    assert_int_equal(step, 1);
    assert_int_equal(tw, 20);
    assert_int_equal(th, 10);
    assert_memory_equal(out, f8, sizeof f8);
    assert_int_equal(plim_snapshot_thumbnail(f8, 3, 20, 10, 20, 128, 64, out, &tw, &th, &step), -1);
    assert_int_equal(plim_snapshot_thumbnail(f8, 1, 20, 10, 19, 128, 64, out, &tw, &th, &step), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_view_is_the_result),
        cmocka_unit_test(test_view_errors),
        cmocka_unit_test(test_view_capacity),
        cmocka_unit_test(test_block),
        cmocka_unit_test(test_init_sizes),
        cmocka_unit_test(test_decimation_and_truncation),
        cmocka_unit_test(test_thumbnail),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
