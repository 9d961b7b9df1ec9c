/*
 * size_board.c - the smallest board a microcontroller build links: what
 * `make size` links for Cortex-M7 (newlib, nosys specs, --gc-sections), so
 * that the image holds what a board's entry points reach and no more.
 * Never run; it exists to be linked and measured (tools/size.sh).
 *
 * It calls what a line-sensor board calls, as plim-sensor does on Linux
 * (firmware/board/linux/sensor_main.c):
 *  - start: plim_sensor_init(), plim_sensor_load() through the board's
 *    configuration store (plim_store_ops_t), plim_sensor_start_locked();
 *  - measurement: plim_sensor_tape(), and when its gen changes the tape set
 *    up anew for the family and ID the registers hold (plim_seq_init_id(),
 *    so a plim_seq_t in RAM: the register contract lets a master choose
 *    another tape), plim_det_config_default(), plim_measure_init(); then per
 *    capture plim_measure_profile() (a line) or plim_measure_frame() (rows),
 *    and plim_sensor_publish();
 *  - the bus: board_request(), one register read (functions 03/04,
 *    plim_sensor_fill()) or write (06/16, plim_sensor_write(), which saves
 *    through the store on command save), plim_sensor_count().
 * Both run from one polled main loop here; a board that serves the bus
 * from an interrupt or another task adds the two stacks (tools/size.sh
 * reports both entry points).
 *
 * No start-up files are linked (-nostartfiles): the board's own reset
 * handler (board_reset: .data, .bss, main) and its vector table, as a
 * board has them, in place of newlib's crt0, exit and atexit.
 *
 * What the board owns is static here, so that the image's .bss is the RAM
 * a board needs but for the stack: the sensor state (plim_sensor_t), the
 * measurement context with its track (plim_measure_t), the sequence
 * (plim_seq_t), the register image and a request's registers, the
 * detector's workspace for profiles of BOARD_N samples and one such line
 * (the capture buffer), BOARD_N 1024 unless -D. A board that reads frames
 * needs plim_measure_work_bytes(w, w, h) instead, and its frame buffer.
 * The port (lock, clock, store, CRC) is a stand-in of a few bytes: a real
 * board's flash file system and capture are its own.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "config_store.h"
#include "measure.h"
#include "plim/detect.h"
#include "plim/seq.h"
#include "plim_registers.h"
#include "sensor.h"

#ifndef BOARD_N
#define BOARD_N 1024u
#endif
#if BOARD_N < PLIM_DET_MIN_SAMPLES || BOARD_N > PLIM_DET_MAX_SAMPLES
#error "BOARD_N outside the detector's profile lengths"
#endif
#define BOARD_WORK_BYTES PLIM_DET_WORK_BYTES(BOARD_N) /* measure.c: need_bytes(n, 0, 0) */

/* ------------------------------------------------------------ the board's hardware */

/* Written by the capture DMA, the UART and the clock's interrupt. */
static volatile uint64_t clock_ns;
static volatile uint32_t capture_rows; /* 1: a line; more: rows of a frame in line[] */
static volatile uint32_t capture_n = BOARD_N;
static volatile uint8_t bus_fn;
static volatile uint16_t bus_addr, bus_n;
static uint16_t board_bus[PLIM_REGMAP_SIZE]; /* the request's values, then the reply's */

static void port_lock(void *arg)
{
    (void)arg;
    __asm volatile("cpsid i" ::: "memory");
}

static void port_unlock(void *arg)
{
    (void)arg;
    __asm volatile("cpsie i" ::: "memory");
}

static uint64_t port_now_ns(void *arg)
{
    (void)arg;
    return clock_ns;
}

/* The store: a stand-in for the board's flash file system. */
static int st_handle(void *arg, const char *name)
{
    (void)arg;
    return name[0] ? 3 : -2;
}

static int st_dir(void *arg, int h)
{
    (void)arg;
    return h >= 0 ? 0 : -5;
}

static int st_name(void *arg, int dir, const char *name)
{
    (void)dir;
    return st_handle(arg, name);
}

static long st_write(void *arg, int file, const void *buf, size_t len)
{
    (void)arg;
    (void)buf;
    return file >= 0 ? (long)len : -5;
}

static long st_read(void *arg, int file, void *buf, size_t cap)
{
    (void)arg;
    (void)file;
    (void)buf;
    (void)cap;
    return 0;
}

static int st_rename(void *arg, int dir, const char *from, const char *to)
{
    (void)dir;
    (void)from;
    return st_handle(arg, to) >= 0 ? 0 : -5;
}

/* CRC-32 (IEEE 802.3), bit by bit: a board would use its CRC unit. */
static uint32_t st_crc32(void *arg, uint32_t crc, const void *buf, size_t len)
{
    (void)arg;
    const uint8_t *p = buf;
    crc = ~crc;
    while (len--) {
        crc ^= *p++;
        for (int k = 0; k < 8; k++)
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static const plim_store_ops_t store = {
    .open_dir = st_handle,
    .sync_dir = st_dir,
    .close_dir = st_dir,
    .unlink = st_name,
    .create = st_name,
    .open = st_name,
    .write = st_write,
    .read = st_read,
    .sync = st_dir,
    .close = st_dir,
    .rename = st_rename,
    .crc32 = st_crc32,
    .arg = NULL,
};

static const plim_sensor_port_t port = {
    .lock = port_lock,
    .unlock = port_unlock,
    .now_ns = port_now_ns,
    .store = &store,
    .arg = NULL,
};

/* ------------------------------------------------------------ what the board owns */

static plim_sensor_t board_sensor;
static plim_measure_t board_meas;
static plim_seq_t board_seq;
static uint16_t board_image[PLIM_REGMAP_SIZE];
static uint32_t board_work[BOARD_WORK_BYTES / 4u]; /* 4-byte aligned */
static uint16_t board_line[BOARD_N];

/* ------------------------------------------------------------ the bus */

/* One register request: 0, or the Modbus exception code. values: a
 * write's n registers; a read's reply goes there. Global, so that
 * tools/stack_depth.py finds it by name. */
int board_request(uint8_t fn, uint16_t addr, uint16_t n, uint16_t *values);
int board_request(uint8_t fn, uint16_t addr, uint16_t n, uint16_t *values)
{
    char err[96];
    int ex = 0;
    plim_sensor_count(&board_sensor, PLIM_REG_REQUESTS);
    if (n == 0u || n > PLIM_REGMAP_SIZE || addr > PLIM_REGMAP_SIZE - n) {
        ex = 2;
    } else if (fn == 3u || fn == 4u) {
        plim_sensor_fill(&board_sensor, board_image, port_now_ns(NULL));
        memcpy(values, &board_image[addr], n * sizeof *values);
    } else if (fn == 6u || fn == 16u) {
        ex = plim_sensor_write(&board_sensor, addr, n, values, err, sizeof err);
    } else {
        ex = 1;
    }
    if (ex != 0)
        plim_sensor_count(&board_sensor, PLIM_REG_EXCEPTIONS);
    return ex;
}

/* ------------------------------------------------------------ reset */

/* The image links no start-up files (-nostartfiles): a board brings its
 * own reset handler and vector table, as these. The handler copies .data
 * from flash, clears .bss and calls main; nothing runs after main (no
 * exit, no atexit, no constructors: the C here has none). The symbols are
 * the linker script's: __data_start, _edata, __bss_start__, __bss_end__
 * and _stack are the default script's; board_data_load, where .data is
 * in flash, a board's own script gives (make size: --defsym). */
extern uint32_t __data_start[], _edata[], __bss_start__[], __bss_end__[], _stack[];
extern const uint32_t board_data_load[];
int main(void);
void board_reset(void);
static void board_fault(void);

/* The Cortex-M7's 16 system entries: the initial stack, reset, NMI, the
 * four faults, SVCall, debug, PendSV, SysTick. A device's interrupt
 * entries follow (4 bytes each: the capture DMA's, the UART's, the
 * clock's; a part lists all of its, e.g. 150 on an STM32H7). */
__attribute__((used, section(".vectors"))) static void (*const board_vectors[16])(void) = {
    (void (*)(void))(uintptr_t)_stack, board_reset, board_fault, board_fault, board_fault,
    board_fault, board_fault, NULL, NULL, NULL, NULL, board_fault, board_fault, NULL,
    board_fault, board_fault,
};

static void board_fault(void)
{
    for (;;)
        __asm volatile("wfi");
}

void board_reset(void)
{
    /* the vector table's address: SCB->VTOR, so that the table is linked */
    *(volatile uint32_t *)0xE000ED08u = (uint32_t)(uintptr_t)board_vectors;
    const uint32_t *src = board_data_load;
    for (uint32_t *dst = __data_start; dst < _edata;)
        *dst++ = *src++;
    for (uint32_t *dst = __bss_start__; dst < __bss_end__;)
        *dst++ = 0u;
    (void)main();
    board_fault();
}

/* ------------------------------------------------------------ the loop */

/* The tape, limits and tracking the registers hold: PLIM_OK or an error. */
static int board_setup(const plim_sensor_tape_t *t)
{
    int err = plim_seq_init_id(&board_seq, t->degree, t->id);
    if (err != PLIM_OK)
        return err;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &board_seq);
    cfg.pitch_um = t->pitch_um;
    cfg.min_bits = t->min_bits;
    cfg.max_false_log2_q16 = -(int32_t)(t->integrity << 16);
    return plim_measure_init(&board_meas, &cfg, &t->track, board_work, sizeof board_work);
}

int main(void)
{
    char err[96];
    plim_sensor_init(&board_sensor, &port);
    board_sensor.config_path = "plim.cfg";
    (void)plim_sensor_load(&board_sensor, err, sizeof err);
    plim_sensor_start_locked(&board_sensor);
    uint32_t gen = UINT32_MAX;
    for (;;) {
        plim_sensor_tape_t tape;
        plim_sensor_tape(&board_sensor, &tape);
        if (tape.gen != gen) {
            if (board_setup(&tape) != PLIM_OK)
                return 1;
            gen = tape.gen;
        }
        const uint64_t t_ns = clock_ns;
        const uint32_t rows = capture_rows, n = capture_n;
        plim_reading_t r;
        if (rows <= 1u)
            (void)plim_measure_profile(&board_meas, board_line, n, t_ns / 1000u, &r);
        else
            (void)plim_measure_frame(&board_meas, board_line, 1u, n / rows, rows, n / rows, t_ns / 1000u, &r);
        plim_sensor_publish(&board_sensor, &r, t_ns, clock_ns);
        if (bus_fn != 0u) {
            (void)board_request(bus_fn, bus_addr, bus_n, board_bus);
            bus_fn = 0;
        }
    }
}
