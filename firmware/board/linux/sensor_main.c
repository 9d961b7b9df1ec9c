/*
 * sensor_main.c - plim-sensor: frames in, position out over Modbus
 * (docs/conventions.md section 6, docs/sensor.md).
 *
 *   plim-sensor --source SPEC [--rate HZ] [--config PATH]
 *               (--port DEV [--baud 19200] [--parity E] [--stop 1] [--slave 1]
 *                [--rs485 kernel|rts-up|rts-down] [--rtu-slack-us US]
 *               | --tcp HOST:PORT [--tcp-max-clients N] [--tcp-timeout-ms MS]
 *                 [--tcp-idle-s S] [--tcp-keepalive-s S])
 *               [--degree M --id K] [--pitch-um P] [--read-only] [--debug]
 *   plim-sensor --version | --help
 *
 * Two threads: the measurement thread takes frames from the source, runs
 * the core (frame stage, then detector) and publishes each reading; the
 * main thread serves Modbus from the published state. Messages go to
 * standard error (the journal, under systemd). Exit status: 0 after
 * SIGTERM or SIGINT, 1 when the port or the source fails, 2 on bad options
 * (a value that can never work: an unknown source or source key, a --tcp
 * address that does not resolve), with the usage.
 */
#include <errno.h>
#include <getopt.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "mb_server.h"
#include "measure.h"
#include "plim/detect.h"
#include "plim/seq.h"
#include "sensor.h"
#include "sensor_port.h"
#include "snapshot.h"
#include "source.h"

_Static_assert(PLIM_ERROR_CODE_OK == PLIM_DET_OK && PLIM_ERROR_CODE_BAD_INPUT == PLIM_DET_BAD_INPUT &&
                   PLIM_ERROR_CODE_SATURATED == PLIM_DET_SATURATED,
               "error_code values follow plim_det_status_t");

static const char *prog = "plim-sensor";
static volatile sig_atomic_t stop_flag;

static void usage(FILE *f)
{
    fprintf(f,
            "usage: %s --source SPEC [--rate HZ] [--config PATH]\n"
            "       (--port DEV [--baud 19200] [--parity E|O|N] [--stop 1|2] [--slave 1]\n"
            "        [--rs485 kernel|rts-up|rts-down] [--rtu-slack-us US]\n"
            "       | --tcp HOST:PORT [--tcp-max-clients 16] [--tcp-timeout-ms 1000]\n"
            "         [--tcp-idle-s 120] [--tcp-keepalive-s 30])\n"
            "       [--degree M --id K] [--pitch-um P] [--read-only] [--loop] [--debug]\n"
            "       %s --version | --help\n"
            "sources: profiles:PATH (- for stdin), frames:DIR, sim[:k=v,...], libcamera[:ID]\n"
            "--tcp: HOST:PORT, [IPV6]:PORT or :PORT (every address); port 0: any free port\n"
            "--tcp-max-clients: connections at once (1..64); a new one closes the client\n"
            "  idle longest when full\n"
            "--tcp-timeout-ms: a request must arrive whole, and a reply be read, within it\n"
            "--tcp-idle-s: a client without a request this long is closed (0: never)\n"
            "--tcp-keepalive-s: TCP keepalive probes after this long idle (0: none)\n"
            "--rtu-slack-us: added to the RTU silent intervals t1.5 and t3.5 for a port\n"
            "  that delivers bytes late (UART FIFO, USB adapter); default 0\n"
            "--read-only: every Modbus write gets exception 01 and changes nothing\n"
            "--loop: profiles:PATH starts again from its first line at the end\n"
            "--rate: frames per second for profiles, frames and sim (default 100)\n"
            "--baud, --parity, --stop, --slave, --degree, --id, --pitch-um override the\n"
            "configuration file (PATH, saved with the save command; docs/registers.md)\n",
            prog, prog);
}

static int bad_option(const char *what, const char *value)
{
    fprintf(stderr, "%s: %s '%s'\n", prog, what, value);
    usage(stderr);
    return 2;
}

static int parse_long(const char *s, long lo, long hi, long *out)
{
    char *end = NULL;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end != '\0' || v < lo || v > hi)
        return 0;
    *out = v;
    return 1;
}

/* ------------------------------------------------------------ measurement */

typedef struct {
    plim_sensor_t *s;
    plim_source_t *src;
    plim_snapshot_t *snap;
} measure_arg_t;

/* ------------------------------------------------------------ snapshot */

/* The snapshot block (snapshot.h) at full resolution, and what gathering
 * one frame for it takes: the frame's profile, the detector's view of it,
 * a thumbnail. */
static uint16_t snap_regs[PLIM_SNAP_FULL_REGS];
static uint16_t snap_profile[PLIM_DET_MAX_SAMPLES];
static int32_t snap_edge_q16[PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES)];
static uint8_t snap_edge_flags[PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES)];
static int32_t snap_cell_q16[PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 1u];
static uint8_t snap_cell_flags[PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES)];
static uint8_t snap_thumb[PLIM_SNAP_THUMB_W * PLIM_SNAP_THUMB_H];
static uint32_t snap_det_work[PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) / 4u + 2u];

/* Freeze frame f, whose reading r was just published: its profile (a line
 * profile as it came, for a frame the frame stage's again), the detector's
 * cold decode of that profile with its view, the band and a thumbnail. */
static void snapshot_take(plim_snapshot_t *sn, plim_sensor_t *s, const plim_det_config_t *cfg,
                          const plim_frame_buf_t *f, const plim_reading_t *r)
{
    static plim_det_result_t vres;
    static plim_det_view_t view;
    static plim_frame_info_t band;
    plim_snap_frame_t sf;
    memset(&sf, 0, sizeof sf);
    sf.reading = r;
    sf.frame_w = f->w;
    sf.frame_h = f->h;
    const uint32_t n = f->w <= PLIM_DET_MAX_SAMPLES ? f->w : 0u;
    int have_profile = 0;
    if (f->h == 1u && n > 0u) {
        for (uint32_t i = 0; i < n; i++)
            snap_profile[i] = f->bytes_per_px == 2u ? ((const uint16_t *)f->pixels)[i]
                                                    : ((const uint8_t *)f->pixels)[i];
        have_profile = 1;
    } else if (f->h > 1u && n > 0u) {
        void *rows = malloc(plim_frame_work_bytes(f->h) + 8u);
        memset(&band, 0, sizeof band);
        if (rows && plim_frame_profile(f->pixels, f->bytes_per_px, f->w, f->h, f->stride,
                                       snap_profile, rows, plim_frame_work_bytes(f->h),
                                       &band) == PLIM_OK) {
            have_profile = 1;
            sf.band = &band;
        }
        free(rows);
        uint32_t tw = 0, th = 0, step = 0;
        if (plim_snapshot_thumbnail(f->pixels, f->bytes_per_px, f->w, f->h, f->stride,
                                    PLIM_SNAP_THUMB_W, PLIM_SNAP_THUMB_H, snap_thumb, &tw, &th,
                                    &step) == 0) {
            sf.thumb = snap_thumb;
            sf.thumb_w = tw;
            sf.thumb_h = th;
            sf.thumb_step = step;
        }
    }
    if (have_profile) {
        sf.profile = snap_profile;
        sf.n = n;
        view.edge_q16 = snap_edge_q16;
        view.edge_flags = snap_edge_flags;
        view.max_edges = (uint32_t)(sizeof snap_edge_flags);
        view.cell_q16 = snap_cell_q16;
        view.cell_flags = snap_cell_flags;
        view.max_cells = (uint32_t)(sizeof snap_cell_flags);
        (void)plim_det_run_view(cfg, NULL, snap_profile, n, snap_det_work, sizeof snap_det_work,
                                &vres, &view);
        sf.view_res = &vres;
        sf.view = &view;
    }
    plim_snapshot_store(sn, s, &sf);
}

/* Latency, end of exposure to registers, 1 us bins: the run's summary. */
#define LAT_BINS 20000u
static uint32_t lat_hist[LAT_BINS + 1u];
static uint32_t lat_max_us;

static void latency_count(uint64_t exposure_end_ns, uint64_t published_ns)
{
    const uint64_t lat = published_ns > exposure_end_ns ? (published_ns - exposure_end_ns) / 1000u : 0u;
    lat_hist[lat < LAT_BINS ? lat : LAT_BINS]++;
    if (lat > lat_max_us)
        lat_max_us = (uint32_t)(lat > UINT32_MAX ? UINT32_MAX : lat);
}

/* median, p99, max, count (0s when no frame); read after the thread ended */
static void latency_summary(uint32_t *p50, uint32_t *p99, uint32_t *max, uint32_t *count)
{
    uint64_t total = 0, acc = 0;
    for (size_t i = 0; i <= LAT_BINS; i++)
        total += lat_hist[i];
    *p50 = *p99 = 0;
    int got50 = 0;
    for (size_t i = 0; i <= LAT_BINS && total; i++) {
        acc += lat_hist[i];
        if (!got50 && 2u * acc >= total) {
            *p50 = (uint32_t)i;
            got50 = 1;
        }
        if (100u * acc >= 99u * total) {
            *p99 = (uint32_t)i;
            break;
        }
    }
    *max = lat_max_us;
    *count = (uint32_t)total;
}

static void *measure(void *argp)
{
    measure_arg_t *a = argp;
    plim_sensor_t *s = a->s;
    static plim_seq_t seq;
    static plim_measure_t m;
    static uint16_t profile8[PLIM_DET_MAX_SAMPLES];
    void *work = NULL;
    size_t work_bytes = 0;
    plim_det_config_t cfg;
    plim_sensor_tape_t tape;
    memset(&tape, 0, sizeof tape);
    uint32_t gen = UINT32_MAX;
    unsigned long bad_logged = 0;
    char err[512];
    while (!stop_flag) {
        plim_frame_buf_t f;
        const int rc = a->src->next(a->src, &f, err, sizeof err);
        if (rc == PLIM_SRC_END) {
            plim_sensor_source_ended(s); /* before the message that says so */
            fprintf(stderr, "%s: source %s ended: serving the last result\n", prog, a->src->name);
            break;
        }
        if (rc == PLIM_SRC_ERROR) {
            fprintf(stderr, "%s: source %s failed: %s\n", prog, a->src->name, err);
            exit(1);
        }
        plim_reading_t r;
        memset(&r, 0, sizeof r);
        if (rc == PLIM_SRC_BAD) {
            if (bad_logged++ < 20u || bad_logged % 1000u == 0u)
                fprintf(stderr, "%s: bad frame (%lu so far): %s\n", prog, bad_logged, err);
            r.seq = f.seq;
            r.status = PLIM_DET_BAD_INPUT;
            const uint64_t now = plim_now_ns();
            r.t_us = now / 1000u;
            const int snap_due = plim_snapshot_due(a->snap, s); /* asked before it was published */
            plim_sensor_publish(s, &r, now, now);
            latency_count(now, now);
            if (snap_due) {
                plim_snap_frame_t sf;
                memset(&sf, 0, sizeof sf);
                sf.reading = &r;
                plim_snapshot_store(a->snap, s, &sf);
            }
            continue;
        }
        /* the workspace for this frame's size, the measurement context for
         * the tape and limits the registers hold now */
        const size_t need = plim_measure_work_bytes(f.w, f.h > 1u ? f.w : 0u, f.h > 1u ? f.h : 0u);
        plim_sensor_tape(s, &tape);
        if (need > work_bytes || tape.gen != gen) {
            if (need > work_bytes) {
                free(work);
                work = malloc(need);
                work_bytes = work ? need : 0u;
                if (!work) {
                    fprintf(stderr, "%s: out of memory for a %ux%u frame\n", prog, f.w, f.h);
                    exit(1);
                }
            }
            if (plim_seq_init_id(&seq, tape.degree, tape.id) != PLIM_OK) {
                fprintf(stderr, "%s: tape family %u ID %u: not held by this firmware\n", prog,
                        tape.degree, tape.id);
                exit(1);
            }
            plim_det_config_default(&cfg, &seq);
            cfg.pitch_um = tape.pitch_um;
            cfg.min_bits = tape.min_bits;
            cfg.max_false_log2_q16 = -(int32_t)(tape.integrity << 16);
            if (plim_measure_init(&m, &cfg, &tape.track, work, work_bytes) != PLIM_OK) {
                fprintf(stderr, "%s: the detector refuses its configuration\n", prog);
                exit(1);
            }
            gen = tape.gen;
        }
        const uint64_t t_us = f.exposure_end_ns / 1000u;
        int merr;
        if (f.h == 1u) {
            const uint16_t *prof = f.pixels;
            if (f.bytes_per_px != 2u) {
                const uint8_t *p8 = f.pixels;
                for (uint32_t i = 0; i < f.w && i < PLIM_DET_MAX_SAMPLES; i++)
                    profile8[i] = p8[i];
                prof = profile8;
            }
            merr = plim_measure_profile(&m, prof, f.w, t_us, &r);
        } else {
            merr = plim_measure_frame(&m, f.pixels, f.bytes_per_px, f.w, f.h, f.stride, t_us, &r);
        }
        if (merr != PLIM_OK && merr != PLIM_E_FLAT && merr != PLIM_E_SATURATED &&
            (bad_logged++ < 20u || bad_logged % 1000u == 0u))
            fprintf(stderr, "%s: frame %llu (%ux%u): %s\n", prog, (unsigned long long)f.seq, f.w,
                    f.h, plim_strerror(merr));
        r.seq = f.seq;
        /* a request before this frame is published: the frame is the first
         * (or a later) one published after it */
        const int snap_due = plim_snapshot_due(a->snap, s);
        const uint64_t published = plim_now_ns();
        plim_sensor_publish(s, &r, f.exposure_end_ns, published);
        latency_count(f.exposure_end_ns, published);
        if (snap_due)
            snapshot_take(a->snap, s, &cfg, &f, &r);
    }
    free(work);
    return NULL;
}

/* ------------------------------------------------------------ main */

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

int main(int argc, char **argv)
{
    enum { O_PORT = 256, O_BAUD, O_PARITY, O_STOP, O_SLAVE, O_RS485, O_TCP, O_SOURCE, O_RATE,
           O_CONFIG, O_DEGREE, O_ID, O_PITCH, O_DEBUG, O_HELP, O_LOOP, O_VERSION, O_SLACK,
           O_TCP_MAX, O_TCP_TIMEOUT, O_TCP_IDLE, O_TCP_KEEPALIVE, O_READ_ONLY };
    static const struct option longopts[] = {
        {"port", required_argument, 0, O_PORT},     {"baud", required_argument, 0, O_BAUD},
        {"parity", required_argument, 0, O_PARITY}, {"stop", required_argument, 0, O_STOP},
        {"slave", required_argument, 0, O_SLAVE},   {"rs485", required_argument, 0, O_RS485},
        {"tcp", required_argument, 0, O_TCP},       {"source", required_argument, 0, O_SOURCE},
        {"rate", required_argument, 0, O_RATE},     {"config", required_argument, 0, O_CONFIG},
        {"degree", required_argument, 0, O_DEGREE}, {"id", required_argument, 0, O_ID},
        {"pitch-um", required_argument, 0, O_PITCH}, {"debug", no_argument, 0, O_DEBUG},
        {"help", no_argument, 0, O_HELP},           {"loop", no_argument, 0, O_LOOP},
        {"version", no_argument, 0, O_VERSION},     {"rtu-slack-us", required_argument, 0, O_SLACK},
        {"tcp-max-clients", required_argument, 0, O_TCP_MAX},
        {"tcp-timeout-ms", required_argument, 0, O_TCP_TIMEOUT},
        {"tcp-idle-s", required_argument, 0, O_TCP_IDLE},
        {"tcp-keepalive-s", required_argument, 0, O_TCP_KEEPALIVE},
        {"read-only", no_argument, 0, O_READ_ONLY},
        {0, 0, 0, 0}};
    plim_mb_options_t mo;
    memset(&mo, 0, sizeof mo);
    mo.tcp_max_clients = 16;
    mo.tcp_timeout_ms = 1000;
    mo.tcp_idle_s = 120;
    mo.tcp_keepalive_s = 30;
    const char *source = NULL, *config = NULL;
    double rate = 100.0;
    int loop = 0, read_only = 0;
    struct { const char *name; long value; } over[8];
    int nover = 0;
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "", longopts, NULL)) != -1) {
        long v = 0;
        char *end = NULL;
        switch (c) {
        case O_PORT: mo.port = optarg; break;
        case O_TCP: mo.tcp = optarg; break;
        case O_RS485:
            if (strcmp(optarg, "kernel") != 0 && strcmp(optarg, "rts-up") != 0 &&
                strcmp(optarg, "rts-down") != 0)
                return bad_option("--rs485 must be kernel, rts-up or rts-down, not", optarg);
            mo.rs485 = optarg;
            break;
        case O_SOURCE: source = optarg; break;
        case O_CONFIG: config = optarg; break;
        case O_DEBUG: mo.debug = 1; break;
        case O_LOOP: loop = 1; break;
        case O_READ_ONLY: read_only = 1; break;
        case O_HELP: usage(stdout); return 0;
        case O_VERSION:
            printf("%s %u.%u (register map %u)\n", prog, PLIM_SENSOR_FW_MAJOR, PLIM_SENSOR_FW_MINOR,
                   PLIM_REGMAP_VERSION);
            return 0;
        case O_TCP_MAX:
            if (!parse_long(optarg, 1, PLIM_MB_MAX_CLIENTS, &v))
                return bad_option("--tcp-max-clients must be 1..64, not", optarg);
            mo.tcp_max_clients = (int)v;
            break;
        case O_TCP_TIMEOUT:
            if (!parse_long(optarg, 1, 600000, &v))
                return bad_option("--tcp-timeout-ms must be 1..600000 ms, not", optarg);
            mo.tcp_timeout_ms = (int)v;
            break;
        case O_TCP_IDLE:
            if (!parse_long(optarg, 0, 86400, &v))
                return bad_option("--tcp-idle-s must be 0..86400 s, not", optarg);
            mo.tcp_idle_s = (int)v;
            break;
        case O_TCP_KEEPALIVE:
            if (!parse_long(optarg, 0, 7200, &v))
                return bad_option("--tcp-keepalive-s must be 0..7200 s, not", optarg);
            mo.tcp_keepalive_s = (int)v;
            break;
        case O_SLACK:
            if (!parse_long(optarg, 0, 1000000, &v))
                return bad_option("--rtu-slack-us must be 0..1000000 us, not", optarg);
            mo.rtu_slack_us = (int)v;
            break;
        case O_RATE:
            rate = strtod(optarg, &end);
            if (end == optarg || *end != '\0' || !(rate > 0.0 && rate <= 100000.0))
                return bad_option("--rate must be a number of frames per second in (0, 100000], not", optarg);
            break;
        case O_BAUD:
            if (!parse_long(optarg, 1200, 115200, &v) || v % 100 != 0)
                return bad_option("--baud must be one of 1200 2400 4800 9600 19200 38400 57600 115200, not", optarg);
            over[nover].name = "baud", over[nover++].value = v / 100;
            break;
        case O_PARITY: {
            const char p = optarg[1] == '\0' ? optarg[0] : '?';
            const long code = (p == 'N' || p == 'n') ? 0 : (p == 'O' || p == 'o') ? 1 : (p == 'E' || p == 'e') ? 2 : -1;
            if (code < 0)
                return bad_option("--parity must be N, E or O, not", optarg);
            over[nover].name = "parity", over[nover++].value = code;
            break;
        }
        case O_STOP:
            if (!parse_long(optarg, 1, 2, &v))
                return bad_option("--stop must be 1 or 2, not", optarg);
            over[nover].name = "stop", over[nover++].value = v;
            break;
        case O_SLAVE:
            if (!parse_long(optarg, 1, 247, &v))
                return bad_option("--slave must be 1..247, not", optarg);
            over[nover].name = "slave", over[nover++].value = v;
            break;
        case O_DEGREE:
            if (!parse_long(optarg, 7, 24, &v))
                return bad_option("--degree must be 7..24, not", optarg);
            over[nover].name = "tape_degree", over[nover++].value = v;
            break;
        case O_ID:
            if (!parse_long(optarg, 0, 65535, &v))
                return bad_option("--id must be 0..65535, not", optarg);
            over[nover].name = "tape_id", over[nover++].value = v;
            break;
        case O_PITCH:
            if (!parse_long(optarg, 10, 65535, &v))
                return bad_option("--pitch-um must be 10..65535, not", optarg);
            over[nover].name = "pitch", over[nover++].value = v;
            break;
        default:
            return bad_option("unknown option or missing value:", argv[optind - 1]);
        }
        if (nover == (int)(sizeof over / sizeof over[0]))
            nover--; /* a repeated option: the last one wins below */
    }
    if (optind < argc)
        return bad_option("unexpected argument", argv[optind]);
    if (!source)
        return bad_option("--source is required, e.g.", "--source profiles:FILE");
    if (!!mo.port == !!mo.tcp)
        return bad_option("give one of --port DEV (Modbus RTU) and --tcp HOST:PORT (Modbus TCP):",
                          mo.port ? "both given" : "neither given");
    char err[512];
    if (plim_mb_check_options(&mo, err, sizeof err) != 0) {
        fprintf(stderr, "%s: %s\n", prog, err);
        usage(stderr);
        return 2;
    }

    static plim_sensor_t s;
    plim_sensor_init(&s, &plim_sensor_posix);
    s.config_path = config;
    const int loaded = plim_sensor_load(&s, err, sizeof err);
    if (loaded == 1)
        fprintf(stderr, "%s: configuration loaded from %s\n", prog, config);
    else if (config)
        fprintf(stderr, "%s: %s\n", prog, err);
    /* the tape is one pair, written and checked together: --degree without
     * --id means ID 0 (as in plim-detect), --id alone keeps the degree */
    long deg = -1, id = -1;
    for (int i = 0; i < nover; i++) {
        if (strcmp(over[i].name, "tape_degree") == 0)
            deg = over[i].value;
        else if (strcmp(over[i].name, "tape_id") == 0)
            id = over[i].value;
        else if (plim_sensor_set(&s, over[i].name, over[i].value, err, sizeof err) != 0) {
            fprintf(stderr, "%s: %s\n", prog, err);
            return 2;
        }
    }
    if (deg >= 0 || id >= 0) {
        const uint16_t pair[2] = {deg >= 0 ? (uint16_t)deg : s.cfg[PLIM_REG_TAPE_DEGREE],
                                  id >= 0 ? (uint16_t)id : deg >= 0 ? 0u : s.cfg[PLIM_REG_TAPE_ID]};
        if (plim_sensor_write(&s, PLIM_REG_TAPE_DEGREE, 2, pair, err, sizeof err) != 0) {
            fprintf(stderr, "%s: --degree/--id: %s\n", prog, err);
            return 2;
        }
    }
    /* the command line counts as part of what was loaded: 'unsaved' flags
     * changes made over Modbus since the start */
    memcpy(s.saved, s.cfg, sizeof s.saved);
    plim_sensor_start_locked(&s);
    s.read_only = read_only;
    uint16_t image[PLIM_REGMAP_SIZE];
    plim_sensor_fill(&s, image, 0);
    s.active_slave = image[PLIM_REG_SLAVE];
    s.active_baud100 = mo.tcp ? 0 : image[PLIM_REG_BAUD];
    s.active_parity = image[PLIM_REG_PARITY];
    s.active_stop = image[PLIM_REG_STOP];
    mo.slave = image[PLIM_REG_SLAVE];
    mo.baud = image[PLIM_REG_BAUD] * 100;
    mo.parity = "NOE"[image[PLIM_REG_PARITY] % 3u];
    mo.stop = image[PLIM_REG_STOP];

    /* before anything is announced: a stop request from then on is orderly */
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal; /* no SA_RESTART: a blocking call returns */
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    static plim_source_t src;
    const int opened = plim_source_open(&src, source, rate, err, sizeof err);
    if (opened != 0) {
        fprintf(stderr, "%s: %s\n", prog, err);
        if (opened != PLIM_SRC_EUSAGE)
            return 1;
        usage(stderr);
        return 2;
    }
    if (loop)
        plim_src_profiles_loop(&src, 1);
    char bound[128] = "";
    plim_mb_server_t *mb = plim_mb_open(&mo, err, sizeof err, bound, sizeof bound);
    if (!mb) {
        fprintf(stderr, "%s: %s\n", prog, err);
        src.close(&src);
        return 1;
    }
    if (mo.tcp)
        fprintf(stderr, "%s: Modbus TCP listening on %s (%d clients, timeout %d ms, idle %d s, "
                        "keepalive %d s); source %s\n", prog, bound, mo.tcp_max_clients,
                mo.tcp_timeout_ms, mo.tcp_idle_s, mo.tcp_keepalive_s, source);
    else
        fprintf(stderr, "%s: Modbus RTU on %s, %d baud 8%c%d, slave %d; source %s\n", prog, bound,
                mo.baud, mo.parity, mo.stop, mo.slave, source);
    if (read_only || s.locked)
        fprintf(stderr, "%s: %s\n", prog, read_only ? "read-only: every write is refused"
                                                  : "write_lock on: locked until command unlock");
    fflush(stderr);

    static plim_snapshot_t snap;
    if (plim_snapshot_init(&snap, snap_regs, PLIM_SNAP_FULL_REGS, PLIM_DET_MAX_SAMPLES,
                           PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES),
                           PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES),
                           PLIM_SNAP_THUMB_W * PLIM_SNAP_THUMB_H) != 0) {
        fprintf(stderr, "%s: the snapshot block does not fit its registers\n", prog);
        return 1;
    }
    plim_mb_set_snapshot(mb, &snap);
    static measure_arg_t ma;
    ma.s = &s;
    ma.src = &src;
    ma.snap = &snap;
    pthread_t th;
    if (pthread_create(&th, NULL, measure, &ma) != 0) {
        fprintf(stderr, "%s: cannot start the measurement thread\n", prog);
        return 1;
    }
    const int rc = plim_mb_serve(mb, &s, &stop_flag, err, sizeof err);
    if (rc != 0)
        fprintf(stderr, "%s: %s\n", prog, err);
    uint32_t p50, p99, max, count;
    /* the measurement thread is still running: an approximate summary is fine */
    latency_summary(&p50, &p99, &max, &count);
    fprintf(stderr, "%s: stopping; %u frames, latency end of exposure to registers: "
                    "median %u us, p99 %u us, max %u us\n", prog, count, p50, p99, max);
    plim_mb_close(mb);
    /* The measurement thread may be waiting on its source (a camera, a
     * pipe): end the process without running exit handlers under it.
     * Nothing is lost: a configuration save is complete when its reply goes. */
    fflush(NULL);
    _exit(rc == 0 ? 0 : 1);
}
