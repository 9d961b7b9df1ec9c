/*
 * sensor.c - plim-sensor's state and register image (see sensor.h).
 *
 * Position in the registers (register position, int32):
 *   p_um = sign * tape_um * (1 + length_ppm / 1e6) + offset_um
 *   position = round(p_um / unit_um), saturated to -2147483647..2147483647
 * with sign = -1 when direction is inverted and unit_um = 1, 10, 100, 1000.
 * While no valid (or held) reading exists, position reads INT32_MIN.
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config_store.h"
#include "plim/error.h"
#include "sensor.h"
#include "source.h"

#define INVALID_POSITION INT32_MIN
#define VELOCITY_MAX_AGE_NS 200000000u /* 200 ms */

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
        if (strcmp(plim_reg_writable[i].name, name) == 0)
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

static void encode(uint16_t *w, unsigned words, int64_t v)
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
        snprintf(err, errlen, "register %s (%u): %" PRId64 " is not one of its allowed values",
                 ri->name, ri->addr, v);
        return 0;
    }
    if (v < ri->min || v > ri->max) {
        snprintf(err, errlen, "register %s (%u): %" PRId64 " is outside %" PRId64 "..%" PRId64,
                 ri->name, ri->addr, v, ri->min, ri->max);
        return 0;
    }
    return 1;
}

/* Does the firmware hold tape (degree, id)? 1 yes; 0 no with err. */
static int tape_ok(int64_t degree, int64_t id, char *err, size_t errlen)
{
    uint32_t poly;
    int e = plim_seq_poly((unsigned)degree, (uint32_t)id, &poly);
    if (e != PLIM_OK) {
        snprintf(err, errlen, "tape_degree %" PRId64 " with tape_id %" PRId64 ": %s", degree, id,
                 plim_strerror(e));
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------ init, load, save */

void plim_sensor_init(plim_sensor_t *s)
{
    memset(s, 0, sizeof *s);
    pthread_mutex_init(&s->lock, NULL);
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
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    if (!s->config_path) {
        snprintf(err, errlen, "no configuration file (--config): defaults in use");
        return 0;
    }
    int rc = plim_cfg_load(s->config_path, text, sizeof text, err, errlen);
    if (rc == PLIM_CFG_MISSING) {
        snprintf(err, errlen, "%s: no configuration saved yet: defaults in use", s->config_path);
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
    for (char *line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
        lineno++;
        if (*line == '#' || *line == '\0')
            continue;
        char *eq = strchr(line, '=');
        char *end = NULL;
        if (eq)
            *eq = '\0';
        const plim_reg_info_t *ri = eq ? writable_named(line) : NULL;
        const long long v = eq ? strtoll(eq + 1, &end, 10) : 0;
        if (!ri || !ri->readable || end == eq + 1 || (end && *end != '\0')) {
            snprintf(err, errlen, "%s: line %d: '%s' is not a configuration register with a "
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
            n += (size_t)snprintf(text + n, cap - n, "%s=%" PRId64 "\n", ri->name,
                                  decode(ri, &cfg[ri->addr]));
    }
}

/* Save configuration cfg: called with s->lock held, which it lets go while
 * the file is written and synced (only the Modbus thread writes s->cfg and
 * saves, so nothing else changes it meanwhile). 0, or -1 with err. */
static int save_unlocked(plim_sensor_t *s, const uint16_t *cfg, char *err, size_t errlen)
{
    if (!s->config_path) {
        snprintf(err, errlen, "save: plim-sensor was started without --config PATH");
        return -1;
    }
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    config_text(cfg, text, sizeof text);
    pthread_mutex_unlock(&s->lock);
    const int rc = plim_cfg_save(s->config_path, text, err, errlen);
    pthread_mutex_lock(&s->lock);
    if (rc != 0)
        return -1;
    s->last_save_ns = plim_now_ns();
    memcpy(s->saved, cfg, sizeof s->saved);
    return 0;
}

int plim_sensor_save(plim_sensor_t *s, char *err, size_t errlen)
{
    uint16_t cfg[PLIM_REGMAP_SIZE];
    pthread_mutex_lock(&s->lock);
    memcpy(cfg, s->cfg, sizeof cfg);
    int rc = save_unlocked(s, cfg, err, errlen);
    pthread_mutex_unlock(&s->lock);
    return rc;
}

void plim_sensor_start_locked(plim_sensor_t *s)
{
    pthread_mutex_lock(&s->lock);
    s->locked = cfg_get(s, PLIM_REG_WRITE_LOCK) == PLIM_WRITE_LOCK_ON;
    pthread_mutex_unlock(&s->lock);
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
        snprintf(err, errlen, "no configuration register '%s'", name);
        return -1;
    }
    uint16_t w[4];
    encode(w, ri->words, value);
    int ex = plim_sensor_write(s, ri->addr, ri->words, w, err, errlen);
    return ex == 0 ? 0 : -1;
}

/* ------------------------------------------------------------ readings */

void plim_sensor_publish(plim_sensor_t *s, const plim_reading_t *r)
{
    pthread_mutex_lock(&s->lock);
    s->last = *r;
    s->have_last = 1;
    s->frames++;
    if (r->valid) {
        s->valid_frames++;
        if (s->have_valid) {
            s->prev_valid = s->last_valid;
            s->have_prev = 1;
        }
        s->last_valid = *r;
        s->have_valid = 1;
    }
    uint64_t lat = r->published_ns > r->exposure_end_ns ? (r->published_ns - r->exposure_end_ns) / 1000u : 0u;
    s->lat_hist[lat < PLIM_LAT_BINS ? lat : PLIM_LAT_BINS]++;
    if (lat > s->lat_max_us)
        s->lat_max_us = (uint32_t)(lat > UINT32_MAX ? UINT32_MAX : lat);
    pthread_mutex_unlock(&s->lock);
}

void plim_sensor_source_ended(plim_sensor_t *s)
{
    pthread_mutex_lock(&s->lock);
    s->source_ended = 1;
    pthread_mutex_unlock(&s->lock);
}

void plim_sensor_count(plim_sensor_t *s, uint16_t counter_reg)
{
    pthread_mutex_lock(&s->lock);
    if (counter_reg == PLIM_REG_BAD_CRC)
        s->bad_crc++;
    else if (counter_reg == PLIM_REG_FRAMING_ERRORS)
        s->framing_errors++;
    else if (counter_reg == PLIM_REG_EXCEPTIONS)
        s->exceptions++;
    else if (counter_reg == PLIM_REG_REQUESTS)
        s->requests++;
    else if (counter_reg == PLIM_REG_CLIENTS_DROPPED)
        s->clients_dropped++;
    pthread_mutex_unlock(&s->lock);
}

void plim_sensor_tape(plim_sensor_t *s, plim_sensor_tape_t *t)
{
    pthread_mutex_lock(&s->lock);
    t->degree = (unsigned)cfg_get(s, PLIM_REG_TAPE_DEGREE);
    t->id = (uint32_t)cfg_get(s, PLIM_REG_TAPE_ID);
    t->pitch_um = (uint32_t)cfg_get(s, PLIM_REG_PITCH);
    t->min_bits = (uint32_t)cfg_get(s, PLIM_REG_MIN_BITS);
    t->integrity = (uint32_t)cfg_get(s, PLIM_REG_INTEGRITY);
    t->gen = s->tape_gen;
    pthread_mutex_unlock(&s->lock);
}

void plim_sensor_latency(plim_sensor_t *s, uint32_t *p50, uint32_t *p99, uint32_t *max,
                         uint32_t *count)
{
    pthread_mutex_lock(&s->lock);
    uint64_t total = 0;
    for (size_t i = 0; i <= PLIM_LAT_BINS; i++)
        total += s->lat_hist[i];
    *p50 = *p99 = 0;
    uint64_t acc = 0;
    int got50 = 0;
    for (size_t i = 0; i <= PLIM_LAT_BINS && total; i++) {
        acc += s->lat_hist[i];
        if (!got50 && 2u * acc >= total) {
            *p50 = (uint32_t)i;
            got50 = 1;
        }
        if (100u * acc >= 99u * total) {
            *p99 = (uint32_t)i;
            break;
        }
    }
    *max = s->lat_max_us;
    *count = (uint32_t)total;
    pthread_mutex_unlock(&s->lock);
}

/* ------------------------------------------------------------ the image */

static int32_t sat_i32(double v)
{
    if (v >= 2147483647.0)
        return INT32_MAX;
    if (v <= -2147483647.0)
        return -INT32_MAX;
    return (int32_t)lrint(v);
}

static uint16_t sat_u16(double v)
{
    return v <= 0.0 ? 0u : v >= 65535.0 ? 65535u : (uint16_t)lrint(v);
}

static int16_t sat_i16(double v)
{
    return v <= -32767.0 ? -32767 : v >= 32767.0 ? 32767 : (int16_t)lrint(v);
}

static void put(uint16_t *image, uint16_t addr, unsigned words, int64_t v)
{
    encode(&image[addr], words, v);
}

void plim_sensor_fill(plim_sensor_t *s, uint16_t *image, uint64_t now_ns)
{
    memset(image, 0, PLIM_REGMAP_SIZE * sizeof *image);
    pthread_mutex_lock(&s->lock);
    const int inverted = cfg_get(s, PLIM_REG_DIRECTION) != 0;
    const double sign = inverted ? -1.0 : 1.0;
    const double scale = 1.0 + (double)cfg_get(s, PLIM_REG_LENGTH_PPM) * 1e-6;
    const double offset_um = (double)cfg_get(s, PLIM_REG_OFFSET);
    static const double unit_um[4] = {1.0, 10.0, 100.0, 1000.0};
    const uint16_t unit_code = (uint16_t)(cfg_get(s, PLIM_REG_UNIT) & 3);
    const double unit = unit_um[unit_code];
    const uint64_t hold_ns = (uint64_t)cfg_get(s, PLIM_REG_HOLD_MS) * 1000000u;
    relock_if_due(s, now_ns);

    /* the latched reading: the last frame, or the last valid one held */
    const plim_reading_t *r = s->have_last ? &s->last : NULL;
    uint16_t status = 0;
    int valid = 0;
    if (r && r->valid) {
        valid = 1;
    } else if (s->have_valid && hold_ns > 0u && now_ns >= s->last_valid.exposure_end_ns &&
               now_ns - s->last_valid.exposure_end_ns <= hold_ns) {
        status |= PLIM_STATUS_HELD;
        if (r)
            status |= r->flags;
        r = &s->last_valid;
        valid = 1;
    } else if (r) {
        status |= r->flags;
    }
    if (valid)
        status |= PLIM_STATUS_VALID;
    if (r && r->reverse && r->ppb > 0.0)
        status |= PLIM_STATUS_REVERSE;
    if (s->source_ended)
        status |= PLIM_STATUS_SOURCE_ENDED;
    if (memcmp(s->cfg, s->saved, sizeof s->cfg) != 0)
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
        pos = sat_i32((sign * r->tape_um * scale + offset_um) / unit);
    put(image, PLIM_REG_POSITION, 2, pos);
    put(image, PLIM_REG_POSITION_UNIT, 1, unit_code);
    put(image, PLIM_REG_STATUS, 1, status);
    if (r) {
        put(image, PLIM_REG_QUALITY, 1, valid ? r->quality : 0);
        put(image, PLIM_REG_BITS, 1, r->bits > 65535u ? 65535u : r->bits);
        put(image, PLIM_REG_ERRORS, 1, r->errors > 65535u ? 65535u : r->errors);
        put(image, PLIM_REG_PPB, 1, sat_u16(r->ppb * 100.0));
        put(image, PLIM_REG_LATERAL, 1, sat_i16(r->lateral_px * 10.0));
        put(image, PLIM_REG_ANGLE, 1, sat_i16(r->angle_deg * 100.0));
        put(image, PLIM_REG_FRAME, 2, (int64_t)(r->seq & 0xFFFFFFFFu));
        put(image, PLIM_REG_TIMESTAMP, 4, (int64_t)(r->exposure_end_ns / 1000u));
        const uint64_t lat = r->published_ns > r->exposure_end_ns ? (r->published_ns - r->exposure_end_ns) / 1000u : 0u;
        put(image, PLIM_REG_LATENCY, 1, lat > 65535u ? 65535 : (int64_t)lat);
        const uint64_t age = now_ns > r->exposure_end_ns ? (now_ns - r->exposure_end_ns) / 1000000u : 0u;
        put(image, PLIM_REG_AGE, 1, age > 65535u ? 65535 : (int64_t)age);
        if (valid)
            put(image, PLIM_REG_TAPE_UM, 2, sat_i32(r->tape_um));
    }
    put(image, PLIM_REG_ERROR_CODE, 1, s->have_last ? s->last.code : PLIM_ERROR_CODE_NO_FRAME);
    /* velocity from the last two valid frames, both recent */
    if (s->have_prev && valid && now_ns >= s->last_valid.exposure_end_ns &&
        now_ns - s->last_valid.exposure_end_ns <= VELOCITY_MAX_AGE_NS &&
        s->last_valid.exposure_end_ns > s->prev_valid.exposure_end_ns &&
        s->last_valid.exposure_end_ns - s->prev_valid.exposure_end_ns <= VELOCITY_MAX_AGE_NS) {
        const double dt = (double)(s->last_valid.exposure_end_ns - s->prev_valid.exposure_end_ns) * 1e-9;
        const double v_um = sign * scale * (s->last_valid.tape_um - s->prev_valid.tape_um) / dt;
        put(image, PLIM_REG_VELOCITY, 2, sat_i32(v_um / unit));
    }
    put(image, PLIM_REG_FRAMES, 2, s->frames);
    put(image, PLIM_REG_VALID_FRAMES, 2, s->valid_frames);
    put(image, PLIM_REG_BAD_CRC, 2, s->bad_crc);
    put(image, PLIM_REG_FRAMING_ERRORS, 2, s->framing_errors);
    put(image, PLIM_REG_EXCEPTIONS, 2, s->exceptions);
    put(image, PLIM_REG_REQUESTS, 2, s->requests);
    put(image, PLIM_REG_CLIENTS_DROPPED, 2, s->clients_dropped);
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
    pthread_mutex_unlock(&s->lock);
}

/* ------------------------------------------------------------ writes */

static const uint16_t tape_regs[] = {PLIM_REG_TAPE_DEGREE, PLIM_REG_TAPE_ID, PLIM_REG_PITCH,
                                     PLIM_REG_MIN_BITS, PLIM_REG_INTEGRITY};

int plim_sensor_write(plim_sensor_t *s, uint16_t addr, uint16_t n, const uint16_t *values,
                      char *err, size_t errlen)
{
    if (n == 0u) {
        snprintf(err, errlen, "a write of no registers");
        return 3;
    }
    if (s->read_only) {
        snprintf(err, errlen, "read-only: plim-sensor was started with --read-only");
        return 1;
    }
    /* every address a writable register, every register written whole */
    for (uint32_t a = addr; a < (uint32_t)addr + n;) {
        const plim_reg_info_t *ri = a < PLIM_REGMAP_SIZE ? writable_at((uint16_t)a) : NULL;
        if (!ri) {
            snprintf(err, errlen, "address %u is not a writable register", a);
            return 2;
        }
        if (ri->addr != a || a + ri->words > (uint32_t)addr + n) {
            snprintf(err, errlen, "register %s (%u..%u) must be written whole, in one write",
                     ri->name, ri->addr, ri->addr + ri->words - 1u);
            return 2;
        }
        a += ri->words;
    }
    pthread_mutex_lock(&s->lock);
    const uint64_t now = plim_now_ns();
    relock_if_due(s, now);
    if (s->locked && !(n == 1u && addr == PLIM_REG_COMMAND &&
                       (values[0] == PLIM_COMMAND_UNLOCK || values[0] == PLIM_COMMAND_LOCK))) {
        snprintf(err, errlen, "locked (write_lock on): write command unlock (0x%04X) alone first",
                 PLIM_COMMAND_UNLOCK);
        pthread_mutex_unlock(&s->lock);
        return 1;
    }
    uint16_t cfg[PLIM_REGMAP_SIZE];
    memcpy(cfg, s->cfg, sizeof cfg);
    int64_t command = -1;
    for (uint32_t a = addr; a < (uint32_t)addr + n;) {
        const plim_reg_info_t *ri = writable_at((uint16_t)a);
        const int64_t v = decode(ri, &values[a - addr]);
        if (!value_ok(ri, v, err, errlen)) {
            pthread_mutex_unlock(&s->lock);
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
        pthread_mutex_unlock(&s->lock);
        return 3;
    }
    /* the command, on the new configuration */
    if (command == PLIM_COMMAND_PRESET) {
        if (!s->have_last || !s->last.valid) {
            snprintf(err, errlen, "preset: no valid reading to preset");
            pthread_mutex_unlock(&s->lock);
            return 4;
        }
        const plim_reg_info_t *ro = writable_at(PLIM_REG_OFFSET), *rp = writable_at(PLIM_REG_PRESET);
        const double sign = decode(writable_at(PLIM_REG_DIRECTION), &cfg[PLIM_REG_DIRECTION]) ? -1.0 : 1.0;
        const double scale = 1.0 + (double)decode(writable_at(PLIM_REG_LENGTH_PPM), &cfg[PLIM_REG_LENGTH_PPM]) * 1e-6;
        const double off = (double)decode(rp, &cfg[rp->addr]) - sign * s->last.tape_um * scale;
        const int64_t off_um = (int64_t)llround(off);
        if (!value_ok(ro, off_um, err, errlen)) {
            pthread_mutex_unlock(&s->lock);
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
            snprintf(err, errlen, "save: busy, the last save was %" PRIu64 " ms ago (one a second)",
                     (now - s->last_save_ns) / 1000000u);
            pthread_mutex_unlock(&s->lock);
            return 6;
        }
        /* the file first, then the registers: a save that fails changes nothing */
        if (save_unlocked(s, cfg, err, errlen) != 0) {
            pthread_mutex_unlock(&s->lock);
            return 4;
        }
    }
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
    pthread_mutex_unlock(&s->lock);
    return 0;
}
