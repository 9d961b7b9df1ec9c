/*
 * sensor.c - the register contract (see sensor.h). Integers only.
 *
 * Position in the registers (register position, int32), in nm:
 *   p = sign * tape * (1 + length_ppm / 1e6) + offset * 1000
 *   position = round(p / unit), saturated to -2147483647..2147483647
 * with tape the reading's position_nm (|tape| < 2^51), sign -1 when
 * direction is inverted, unit 1000, 10000, 100000 or 1000000 nm (rounded
 * half away from zero). While no valid (or held) reading exists, position
 * reads INT32_MIN.
 */
#include <stddef.h>
#include <string.h>

#include "config_store.h"
#include "plim/error.h"
#include "sensor.h"
#include "text.h"

#define INVALID_POSITION INT32_MIN
#define VELOCITY_MAX_AGE_NS 200000000u /* 200 ms */
/* Status bit jump stays set this long after a reading that jumped, so that
 * a master polling at 1 Hz or faster sees every jump (register jumps counts
 * them). */
#define JUMP_HOLD_NS 1000000000u /* 1 s */

static void lock(plim_sensor_t *s)
{
    s->port.lock(s->port.arg);
}

static void unlock(plim_sensor_t *s)
{
    s->port.unlock(s->port.arg);
}

static uint64_t port_now(const plim_sensor_t *s)
{
    return s->port.now_ns(s->port.arg);
}


/* ------------------------------------------------------------ register helpers */

static const plim_reg_info_t *writable_at(uint16_t addr)
{
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++)
        if (addr >= plim_reg_writable[i].addr &&
            addr < plim_reg_writable[i].addr + plim_reg_writable[i].words)
            return &plim_reg_writable[i];
    return NULL;
}

static const plim_reg_info_t *writable_named(const char *name)
{
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++)
        if (plim_streq(plim_reg_writable[i].name, name))
            return &plim_reg_writable[i];
    return NULL;
}

/* The value of a register from its words (high word first). */
static int64_t decode(const plim_reg_info_t *ri, const uint16_t *w)
{
    uint64_t u = 0;
    for (unsigned i = 0; i < ri->words; i++)
        u = (u << 16) | w[i];
    if (ri->is_signed) {
        const unsigned bits = 16u * ri->words;
        if (bits < 64u && (u >> (bits - 1u)) & 1u)
            return (int64_t)u - (int64_t)(1ull << bits);
    }
    return (int64_t)u;
}

PLIM_NOINLINE static void encode(uint16_t *w, unsigned words, int64_t v)
{
    uint64_t u = (uint64_t)v;
    for (unsigned i = words; i-- > 0;) {
        w[i] = (uint16_t)(u & 0xFFFFu);
        u >>= 16;
    }
}

static int64_t cfg_get(const plim_sensor_t *s, uint16_t addr)
{
    const plim_reg_info_t *ri = writable_at(addr);
    return decode(ri, &s->cfg[ri->addr]);
}

/* Is v allowed in register ri? 1 yes; 0 no with err. */
static int value_ok(const plim_reg_info_t *ri, int64_t v, char *err, size_t errlen)
{
    if (ri->values) {
        for (unsigned i = 0; i < ri->n_values; i++)
            if (ri->values[i] == v)
                return 1;
        plim_fmt(err, errlen, "register %s (%u): %lld is not one of its allowed values", ri->name,
                 ri->addr, (long long)v);
        return 0;
    }
    if (v < ri->min || v > ri->max) {
        plim_fmt(err, errlen, "register %s (%u): %lld is outside %lld..%lld", ri->name, ri->addr,
                 (long long)v, (long long)ri->min, (long long)ri->max);
        return 0;
    }
    return 1;
}

/* Does the firmware hold tape (degree, id)? 1 yes; 0 no with err. */
static int tape_ok(int64_t degree, int64_t id, char *err, size_t errlen)
{
    int e = plim_seq_check_id((unsigned)degree, (uint32_t)id);
    if (e != PLIM_OK) {
        plim_fmt(err, errlen, "tape_degree %lld with tape_id %lld: %s", (long long)degree,
                 (long long)id, plim_strerror(e));
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------ init, load, save */

void plim_sensor_init(plim_sensor_t *s, const plim_sensor_port_t *port)
{
    memset(s, 0, sizeof *s);
    s->port = *port;
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        encode(&s->cfg[ri->addr], ri->words, ri->readable ? ri->def : 0);
    }
    memcpy(s->saved, s->cfg, sizeof s->cfg);
    s->active_slave = PLIM_REG_SLAVE_DEFAULT;
    s->active_baud100 = PLIM_REG_BAUD_DEFAULT;
    s->active_parity = PLIM_REG_PARITY_DEFAULT;
    s->active_stop = PLIM_REG_STOP_DEFAULT;
}

int plim_sensor_load(plim_sensor_t *s, char *err, size_t errlen)
{
    if (!s->config_path) {
        plim_fmt(err, errlen, "no configuration file (--config): defaults in use");
        return 0;
    }
    if (!s->port.store) {
        plim_fmt(err, errlen, "%s: this board has no configuration store: defaults in use",
                 s->config_path);
        s->config_lost = 1;
        return -1;
    }
    char cfg_text[PLIM_CFG_MAX_TEXT + 1u]; /* the configuration's text */
    int rc = plim_cfg_load_ops(s->port.store, s->config_path, cfg_text, sizeof cfg_text, err, errlen);
    if (rc == PLIM_CFG_MISSING) {
        plim_fmt(err, errlen, "%s: no configuration saved yet: defaults in use", s->config_path);
        s->config_lost = 1;
        return 0;
    }
    if (rc == PLIM_CFG_CORRUPT) {
        s->config_lost = 1;
        return -1;
    }
    uint16_t cfg[PLIM_REGMAP_SIZE];
    memcpy(cfg, s->cfg, sizeof cfg);
    int lineno = 0;
    /* the lines that are not empty (strtok's), numbered from 1 */
    for (char *next = cfg_text;;) {
        while (*next == '\n')
            next++;
        if (*next == '\0')
            break;
        char *line = next;
        while (*next != '\0' && *next != '\n')
            next++;
        if (*next == '\n')
            *next++ = '\0';
        lineno++;
        if (*line == '#')
            continue;
        char *eq = line;
        while (*eq != '\0' && *eq != '=')
            eq++;
        if (*eq == '\0')
            eq = NULL;
        const char *end = NULL;
        if (eq)
            *eq = '\0';
        const plim_reg_info_t *ri = eq ? writable_named(line) : NULL;
        const long long v = eq ? plim_parse_i64(eq + 1, &end) : 0;
        if (!ri || !ri->readable || end == eq + 1 || (end && *end != '\0')) {
            plim_fmt(err, errlen, "%s: line %d: '%s' is not a configuration register with a "
                                  "value: defaults in use", s->config_path, lineno, line);
            s->config_lost = 1;
            return -1;
        }
        if (!value_ok(ri, v, err, errlen)) {
            s->config_lost = 1;
            return -1;
        }
        encode(&cfg[ri->addr], ri->words, v);
    }
    if (!tape_ok(decode(writable_at(PLIM_REG_TAPE_DEGREE), &cfg[PLIM_REG_TAPE_DEGREE]),
                 decode(writable_at(PLIM_REG_TAPE_ID), &cfg[PLIM_REG_TAPE_ID]), err, errlen)) {
        s->config_lost = 1;
        return -1;
    }
    memcpy(s->cfg, cfg, sizeof cfg);
    memcpy(s->saved, cfg, sizeof cfg);
    s->tape_gen++;
    return 1;
}

/* The file's text for configuration cfg: name=value per readable register. */
static void config_text(const uint16_t *cfg, char *text, size_t cap)
{
    size_t n = 0;
    text[0] = '\0';
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE && n < cap; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        if (ri->readable)
            n += (size_t)plim_fmt(text + n, cap - n, "%s=%lld\n", ri->name,
                                  (long long)decode(ri, &cfg[ri->addr]));
    }
}

/* Save configuration cfg: called with the lock held, which it lets go while
 * the file is written and synced (only the bus side writes s->cfg and
 * saves, so nothing else changes it meanwhile). 0, or -1 with err. */
static int save_unlocked(plim_sensor_t *s, const uint16_t *cfg, char *err, size_t errlen)
{
    if (!s->config_path || !s->port.store) {
        plim_fmt(err, errlen, "save: plim-sensor was started without --config PATH");
        return -1;
    }
    /* the configuration's text: every line fits (plim_registers.h) */
    char cfg_text[PLIM_REG_CONFIG_TEXT_MAX + 1u];
    _Static_assert(PLIM_REG_CONFIG_TEXT_MAX <= PLIM_CFG_MAX_TEXT, "the store takes the text");
    config_text(cfg, cfg_text, sizeof cfg_text);
    unlock(s);
    const int rc = plim_cfg_save_ops(s->port.store, s->config_path, cfg_text, err, errlen);
    lock(s);
    if (rc != 0)
        return -1;
    s->last_save_ns = port_now(s);
    memcpy(s->saved, cfg, sizeof s->saved);
    return 0;
}

int plim_sensor_save(plim_sensor_t *s, char *err, size_t errlen)
{
    uint16_t cfg[PLIM_REGMAP_SIZE];
    lock(s);
    memcpy(cfg, s->cfg, sizeof cfg);
    int rc = save_unlocked(s, cfg, err, errlen);
    unlock(s);
    return rc;
}

void plim_sensor_start_locked(plim_sensor_t *s)
{
    lock(s);
    s->locked = cfg_get(s, PLIM_REG_WRITE_LOCK) == PLIM_WRITE_LOCK_ON;
    unlock(s);
}

/* With s->lock held: lock again when an unlock has run out. */
static void relock_if_due(plim_sensor_t *s, uint64_t now_ns)
{
    if (cfg_get(s, PLIM_REG_WRITE_LOCK) == PLIM_WRITE_LOCK_ON && !s->locked &&
        now_ns >= s->unlocked_until_ns)
        s->locked = 1;
}

int plim_sensor_set(plim_sensor_t *s, const char *name, int64_t value, char *err, size_t errlen)
{
    const plim_reg_info_t *ri = writable_named(name);
    if (!ri || !ri->readable) {
        plim_fmt(err, errlen, "no configuration register '%s'", name);
        return -1;
    }
    uint16_t w[4];
    encode(w, ri->words, value);
    int ex = plim_sensor_write(s, ri->addr, ri->words, w, err, errlen);
    return ex == 0 ? 0 : -1;
}

/* ------------------------------------------------------------ readings */

void plim_sensor_publish(plim_sensor_t *s, const plim_reading_t *r, uint64_t exposure_end_ns,
                         uint64_t published_ns)
{
    lock(s);
    plim_published_t p = {*r, exposure_end_ns, published_ns};
    s->last = p;
    s->have_last = 1;
    s->frames++;
    if (r->valid) {
        s->valid_frames++;
        if (r->jump) {
            s->jumps++;
            s->have_jump = 1;
            s->last_jump_ns = exposure_end_ns;
        }
        if (s->have_valid) {
            s->prev_valid = s->last_valid;
            s->have_prev = 1;
        }
        s->last_valid = p;
        s->have_valid = 1;
    }
    unlock(s);
}

void plim_sensor_source_ended(plim_sensor_t *s)
{
    lock(s);
    s->source_ended = 1;
    unlock(s);
}

/* The counter registers (2 words each) and their counts in plim_sensor_t,
 * the bus's own from COUNT_BUS on (plim_sensor_count() bumps those). */
typedef struct counter {
    uint16_t reg, at; /* register address; offset of the uint32_t count */
} counter_t;
#define COUNTER(reg, field) {PLIM_REG_##reg, (uint16_t)offsetof(plim_sensor_t, field)}
static const counter_t counters[] = {
    COUNTER(FRAMES, frames), COUNTER(VALID_FRAMES, valid_frames), COUNTER(JUMPS, jumps),
    COUNTER(BAD_CRC, bad_crc), COUNTER(FRAMING_ERRORS, framing_errors),
    COUNTER(EXCEPTIONS, exceptions), COUNTER(REQUESTS, requests),
    COUNTER(CLIENTS_DROPPED, clients_dropped),
};
#define COUNT_BUS 3u
#define N_COUNTERS (sizeof counters / sizeof counters[0])

static uint32_t *count_at(plim_sensor_t *s, const counter_t *k)
{
    return (uint32_t *)(void *)((char *)s + k->at);
}

void plim_sensor_count(plim_sensor_t *s, uint16_t counter_reg)
{
    lock(s);
    for (size_t i = COUNT_BUS; i < N_COUNTERS; i++)
        if (counters[i].reg == counter_reg)
            (*count_at(s, &counters[i]))++;
    unlock(s);
}

void plim_sensor_tape(plim_sensor_t *s, plim_sensor_tape_t *t)
{
    lock(s);
    t->degree = (unsigned)cfg_get(s, PLIM_REG_TAPE_DEGREE);
    t->id = (uint32_t)cfg_get(s, PLIM_REG_TAPE_ID);
    t->pitch_um = (uint32_t)cfg_get(s, PLIM_REG_PITCH);
    t->min_bits = (uint32_t)cfg_get(s, PLIM_REG_MIN_BITS);
    t->integrity = (uint32_t)cfg_get(s, PLIM_REG_INTEGRITY);
    plim_track_config_default(&t->track);
    t->track.on = cfg_get(s, PLIM_REG_TRACKING) == PLIM_TRACKING_ON;
    t->track.max_accel_mm_s2 = (uint32_t)cfg_get(s, PLIM_REG_MAX_ACCEL);
    t->track.cold_every = (uint32_t)cfg_get(s, PLIM_REG_COLD_EVERY);
    t->track.max_age_us = (uint32_t)cfg_get(s, PLIM_REG_MAX_AGE_MS) * 1000u;
    t->gen = s->tape_gen;
    unlock(s);
}

/* ------------------------------------------------------------ the image */

PLIM_NOINLINE static int32_t sat_i32(int64_t v)
{
    return v >= INT32_MAX ? INT32_MAX : v <= -INT32_MAX ? -INT32_MAX : (int32_t)v;
}

PLIM_NOINLINE static uint16_t sat_u16(int64_t v)
{
    return v <= 0 ? 0u : v >= 65535 ? 65535u : (uint16_t)v;
}

PLIM_NOINLINE static int16_t sat_i16(int64_t v)
{
    return v <= -32767 ? -32767 : v >= 32767 ? 32767 : (int16_t)v;
}

/* v into image at addr, in words words (encode()); one word is v's low 16
 * bits, stored here rather than by a call */
static void put(uint16_t *image, uint16_t addr, unsigned words, int64_t v)
{
    if (words == 1u) {
        image[addr] = (uint16_t)v;
    } else if (words == 2u) {
        image[addr] = (uint16_t)((uint64_t)v >> 16);
        image[addr + 1u] = (uint16_t)v;
    } else
        encode(&image[addr], words, v);
}

/* sign * tape_nm * (1 + ppm / 1e6), nm, for configuration cfg: the
 * correction split so that no product leaves int64 (|tape_nm| < 2^51,
 * |ppm| <= 20000). */
static int64_t corrected_nm(const uint16_t *cfg, int64_t tape_nm)
{
    const int64_t ppm = decode(writable_at(PLIM_REG_LENGTH_PPM), &cfg[PLIM_REG_LENGTH_PPM]);
    const int64_t v = tape_nm + (tape_nm / 1000000) * ppm + plim_div_round((tape_nm % 1000000) * ppm, 1000000);
    return decode(writable_at(PLIM_REG_DIRECTION), &cfg[PLIM_REG_DIRECTION]) ? -v : v;
}

/* The status bits of a frame that was not valid, by its detector status. */
static uint16_t flags_for(int32_t status)
{
    switch (status) {
    case PLIM_DET_NO_TAPE:
    case PLIM_DET_FLAT:
        return PLIM_STATUS_NO_TAPE;
    case PLIM_DET_FEW_BITS:
    case PLIM_DET_NOT_FOUND:
    case PLIM_DET_AMBIGUOUS:
    case PLIM_DET_BAD_FIT:
        return PLIM_STATUS_WEAK;
    case PLIM_DET_SATURATED:
        return PLIM_STATUS_SATURATED;
    case PLIM_DET_BAD_INPUT:
        return PLIM_STATUS_BAD_FRAME;
    default:
        return 0;
    }
}

void plim_sensor_fill(plim_sensor_t *s, uint16_t *image, uint64_t now_ns)
{
    memset(image, 0, PLIM_REGMAP_SIZE * sizeof *image);
    lock(s);
    const int inverted = cfg_get(s, PLIM_REG_DIRECTION) != 0;
    const int64_t offset_nm = cfg_get(s, PLIM_REG_OFFSET) * 1000;
    static const int64_t unit_nm[4] = {1000, 10000, 100000, 1000000};
    const uint16_t unit_code = (uint16_t)(cfg_get(s, PLIM_REG_UNIT) & 3);
    const int64_t unit = unit_nm[unit_code];
    const uint64_t hold_ns = (uint64_t)cfg_get(s, PLIM_REG_HOLD_MS) * 1000000u;
    relock_if_due(s, now_ns);

    /* the latched reading: the last frame, or the last valid one held */
    const plim_published_t *p = s->have_last ? &s->last : NULL;
    uint16_t status = 0;
    int valid = 0;
    if (p && p->r.valid) {
        valid = 1;
    } else if (s->have_valid && hold_ns > 0u && now_ns >= s->last_valid.exposure_end_ns &&
               now_ns - s->last_valid.exposure_end_ns <= hold_ns) {
        status |= PLIM_STATUS_HELD;
        if (p)
            status |= flags_for(p->r.status);
        p = &s->last_valid;
        valid = 1;
    } else if (p) {
        status |= flags_for(p->r.status);
    }
    const plim_reading_t *r = p ? &p->r : NULL;
    if (valid)
        status |= PLIM_STATUS_VALID;
    if (r && r->reverse && r->ppb_q16 > 0u)
        status |= PLIM_STATUS_REVERSE;
    if (valid && r->tracking)
        status |= PLIM_STATUS_TRACKING;
    if (s->have_jump && now_ns >= s->last_jump_ns && now_ns - s->last_jump_ns <= JUMP_HOLD_NS)
        status |= PLIM_STATUS_JUMP;
    if (s->source_ended)
        status |= PLIM_STATUS_SOURCE_ENDED;
    for (size_t i = 0; i < PLIM_REGMAP_SIZE; i++)
        if (s->cfg[i] != s->saved[i])
            status |= PLIM_STATUS_UNSAVED;
    if (s->config_lost)
        status |= PLIM_STATUS_CONFIG_LOST;
    if (inverted)
        status |= PLIM_STATUS_INVERTED;
    if (s->locked)
        status |= PLIM_STATUS_LOCKED;
    if (s->read_only)
        status |= PLIM_STATUS_READ_ONLY;

    int32_t pos = INVALID_POSITION;
    if (valid)
        pos = sat_i32(plim_div_round(corrected_nm(s->cfg, r->position_nm) + offset_nm, unit));
    put(image, PLIM_REG_POSITION, 2, pos);
    put(image, PLIM_REG_POSITION_UNIT, 1, unit_code);
    put(image, PLIM_REG_STATUS, 1, status);
    if (r) {
        put(image, PLIM_REG_QUALITY, 1, valid ? ((int64_t)r->quality_q16 * 100 + 32768) >> 16 : 0);
        put(image, PLIM_REG_BITS, 1, r->bits > 65535u ? 65535u : r->bits);
        put(image, PLIM_REG_ERRORS, 1, r->errors > 65535u ? 65535u : r->errors);
        put(image, PLIM_REG_PPB, 1, sat_u16(plim_div_round((int64_t)r->ppb_q16 * 100, 65536)));
        put(image, PLIM_REG_LATERAL, 1, sat_i16(plim_div_round((int64_t)r->lateral_q16 * 10, 65536)));
        put(image, PLIM_REG_ANGLE, 1, sat_i16(plim_div_round(r->angle_mdeg, 10)));
        put(image, PLIM_REG_FRAME, 2, (int64_t)(r->seq & 0xFFFFFFFFu));
        put(image, PLIM_REG_TIMESTAMP, 4, (int64_t)(p->exposure_end_ns / 1000u));
        const uint64_t lat = p->published_ns > p->exposure_end_ns ? (p->published_ns - p->exposure_end_ns) / 1000u : 0u;
        put(image, PLIM_REG_LATENCY, 1, lat > 65535u ? 65535 : (int64_t)lat);
        const uint64_t age = now_ns > p->exposure_end_ns ? (now_ns - p->exposure_end_ns) / 1000000u : 0u;
        put(image, PLIM_REG_AGE, 1, age > 65535u ? 65535 : (int64_t)age);
        if (valid) {
            put(image, PLIM_REG_TAPE_UM, 2, sat_i32(plim_div_round(r->position_nm, 1000)));
            put(image, PLIM_REG_SIGMA, 1, sat_u16(plim_div_round(r->sigma_nm, 100)));
        }
    }
    put(image, PLIM_REG_ERROR_CODE, 1, s->have_last ? (int64_t)s->last.r.status : PLIM_ERROR_CODE_NO_FRAME);
    /* velocity from the last two valid frames, both recent: units per
     * second from nm over ns (a step of more than 2^43 nm, 8.8 km, between
     * them saturates) */
    if (s->have_prev && valid && now_ns >= s->last_valid.exposure_end_ns &&
        now_ns - s->last_valid.exposure_end_ns <= VELOCITY_MAX_AGE_NS &&
        s->last_valid.exposure_end_ns > s->prev_valid.exposure_end_ns &&
        s->last_valid.exposure_end_ns - s->prev_valid.exposure_end_ns <= VELOCITY_MAX_AGE_NS) {
        const int64_t dt_us = (int64_t)((s->last_valid.exposure_end_ns - s->prev_valid.exposure_end_ns) / 1000u);
        int64_t d_nm = corrected_nm(s->cfg, s->last_valid.r.position_nm) -
                       corrected_nm(s->cfg, s->prev_valid.r.position_nm);
        const int64_t cap = (int64_t)1 << 43;
        d_nm = d_nm > cap ? cap : d_nm < -cap ? -cap : d_nm;
        if (dt_us > 0)
            put(image, PLIM_REG_VELOCITY, 2, sat_i32(plim_div_round(plim_div_round(d_nm * 1000000, dt_us), unit)));
    }
    for (size_t i = 0; i < N_COUNTERS; i++)
        put(image, counters[i].reg, 2, *count_at(s, &counters[i]));
    put(image, PLIM_REG_MAP_VERSION, 1, PLIM_REGMAP_VERSION);
    put(image, PLIM_REG_FIRMWARE_VERSION, 1, PLIM_SENSOR_FW_MAJOR * 256u + PLIM_SENSOR_FW_MINOR);
    put(image, PLIM_REG_ACTIVE_SLAVE, 1, s->active_slave);
    put(image, PLIM_REG_ACTIVE_BAUD, 1, s->active_baud100);
    put(image, PLIM_REG_ACTIVE_PARITY, 1, s->active_parity);
    put(image, PLIM_REG_ACTIVE_STOP, 1, s->active_stop);
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        if (ri->readable)
            memcpy(&image[ri->addr], &s->cfg[ri->addr], ri->words * sizeof *image);
    }
    unlock(s);
}

/* ------------------------------------------------------------ writes */

/* what the measurement side takes from the configuration (plim_sensor_tape) */
static const uint16_t tape_regs[] = {PLIM_REG_TAPE_DEGREE, PLIM_REG_TAPE_ID, PLIM_REG_PITCH,
                                     PLIM_REG_MIN_BITS, PLIM_REG_INTEGRITY, PLIM_REG_TRACKING,
                                     PLIM_REG_MAX_ACCEL, PLIM_REG_COLD_EVERY, PLIM_REG_MAX_AGE_MS};

int plim_sensor_write(plim_sensor_t *s, uint16_t addr, uint16_t n, const uint16_t *values,
                      char *err, size_t errlen)
{
    if (n == 0u) {
        plim_fmt(err, errlen, "a write of no registers");
        return 3;
    }
    if (s->read_only) {
        plim_fmt(err, errlen, "read-only: plim-sensor was started with --read-only");
        return 1;
    }
    /* every address a writable register, every register written whole */
    for (uint32_t a = addr; a < (uint32_t)addr + n;) {
        const plim_reg_info_t *ri = a < PLIM_REGMAP_SIZE ? writable_at((uint16_t)a) : NULL;
        if (!ri) {
            plim_fmt(err, errlen, "address %u is not a writable register", (unsigned)a);
            return 2;
        }
        if (ri->addr != a || a + ri->words > (uint32_t)addr + n) {
            plim_fmt(err, errlen, "register %s (%u..%u) must be written whole, in one write",
                     ri->name, ri->addr, ri->addr + ri->words - 1u);
            return 2;
        }
        a += ri->words;
    }
    lock(s);
    const uint64_t now = port_now(s);
    relock_if_due(s, now);
    if (s->locked && !(n == 1u && addr == PLIM_REG_COMMAND &&
                       (values[0] == PLIM_COMMAND_UNLOCK || values[0] == PLIM_COMMAND_LOCK))) {
        plim_fmt(err, errlen, "locked (write_lock on): write command unlock (0x%04X) alone first",
                 PLIM_COMMAND_UNLOCK);
        unlock(s);
        return 1;
    }
    uint16_t cfg[PLIM_REGMAP_SIZE];
    memcpy(cfg, s->cfg, sizeof cfg);
    int64_t command = -1;
    for (uint32_t a = addr; a < (uint32_t)addr + n;) {
        const plim_reg_info_t *ri = writable_at((uint16_t)a);
        const int64_t v = decode(ri, &values[a - addr]);
        if (!value_ok(ri, v, err, errlen)) {
            unlock(s);
            return 3;
        }
        if (ri->addr == PLIM_REG_COMMAND)
            command = v;
        else
            encode(&cfg[ri->addr], ri->words, v);
        a += ri->words;
    }
    const plim_reg_info_t *rd = writable_at(PLIM_REG_TAPE_DEGREE), *rid = writable_at(PLIM_REG_TAPE_ID);
    if (!tape_ok(decode(rd, &cfg[rd->addr]), decode(rid, &cfg[rid->addr]), err, errlen)) {
        unlock(s);
        return 3;
    }
    /* the command, on the new configuration */
    if (command == PLIM_COMMAND_PRESET) {
        if (!s->have_last || !s->last.r.valid) {
            plim_fmt(err, errlen, "preset: no valid reading to preset");
            unlock(s);
            return 4;
        }
        const plim_reg_info_t *ro = writable_at(PLIM_REG_OFFSET), *rp = writable_at(PLIM_REG_PRESET);
        const int64_t off_um = plim_div_round(decode(rp, &cfg[rp->addr]) * 1000 -
                                             corrected_nm(cfg, s->last.r.position_nm), 1000);
        if (!value_ok(ro, off_um, err, errlen)) {
            unlock(s);
            return 3;
        }
        encode(&cfg[ro->addr], ro->words, off_um);
    } else if (command == PLIM_COMMAND_DEFAULTS) {
        for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
            const plim_reg_info_t *ri = &plim_reg_writable[i];
            encode(&cfg[ri->addr], ri->words, ri->readable ? ri->def : 0);
        }
    } else if (command == PLIM_COMMAND_SAVE) {
        if (s->config_path && s->last_save_ns && now - s->last_save_ns < PLIM_SENSOR_SAVE_GAP_NS) {
            plim_fmt(err, errlen, "save: busy, the last save was %llu ms ago (one a second)",
                     (unsigned long long)((now - s->last_save_ns) / 1000000u));
            unlock(s);
            return 6;
        }
        /* the file first, then the registers: a save that fails changes nothing */
        if (save_unlocked(s, cfg, err, errlen) != 0) {
            unlock(s);
            return 4;
        }
    }
    if (command == PLIM_COMMAND_SNAPSHOT)
        s->snapshot_requests++; /* snapshot.c answers it */
    int tape_changed = 0;
    for (size_t i = 0; i < sizeof tape_regs / sizeof tape_regs[0]; i++)
        tape_changed |= cfg[tape_regs[i]] != s->cfg[tape_regs[i]];
    memcpy(s->cfg, cfg, sizeof cfg);
    if (tape_changed) {
        s->tape_gen++;
        s->have_valid = s->have_prev = 0; /* no holding across a tape change */
    }
    /* write protection: a lock command, else every write served keeps an
     * unlock open for unlock_s more */
    if (cfg_get(s, PLIM_REG_WRITE_LOCK) != PLIM_WRITE_LOCK_ON)
        s->locked = 0;
    else if (command == PLIM_COMMAND_LOCK)
        s->locked = 1;
    else {
        s->locked = 0;
        s->unlocked_until_ns = now + (uint64_t)cfg_get(s, PLIM_REG_UNLOCK_S) * 1000000000u;
    }
    unlock(s);
    return 0;
}
