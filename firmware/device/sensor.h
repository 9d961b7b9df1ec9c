/*
 * sensor.h - the register contract: the latest readings, the configuration
 * registers with their rules (validated writes, commands, write
 * protection, saves), the counters, and the register image a Modbus reply
 * is made from (docs/registers.md). Device layer: integers only, no heap,
 * no OS; the board gives a port (lock, clock, configuration store). No
 * Modbus here (the board's server calls plim_sensor_fill() and
 * plim_sensor_write()) and no capture (the board's measurement calls
 * plim_sensor_publish()).
 *
 * Threads: the measurement side calls plim_sensor_publish(); the bus side
 * plim_sensor_fill() and plim_sensor_write(). Each takes the port's lock,
 * so one reply is made from one consistent state: position, status and the
 * rest of the measurement block always belong to one frame. Only the bus
 * side writes the configuration (and saves it).
 */
#ifndef PLIM_DEVICE_SENSOR_H
#define PLIM_DEVICE_SENSOR_H

#include <stddef.h>
#include <stdint.h>

#include "config_store.h"
#include "measure.h"
#include "plim/seq.h"
#include "plim_registers.h"
#include "plim_version.h"

#define PLIM_SENSOR_FW_MAJOR PLIM_FW_MAJOR
#define PLIM_SENSOR_FW_MINOR PLIM_FW_MINOR

/* What the register contract needs from the board. */
typedef struct plim_sensor_port {
    void (*lock)(void *arg);     /* around every access to the state */
    void (*unlock)(void *arg);
    uint64_t (*now_ns)(void *arg); /* a monotonic clock, ns (the readings' clock) */
    const plim_store_ops_t *store; /* the configuration store (NULL: none) */
    void *arg;
} plim_sensor_port_t;

/* One frame's reading as published: the reading and its times (ns, the
 * port's clock). */
typedef struct plim_published {
    plim_reading_t r;
    uint64_t exposure_end_ns; /* end of exposure */
    uint64_t published_ns;    /* when it reached the registers */
} plim_published_t;

typedef struct plim_sensor {
    plim_sensor_port_t port;
    /* configuration registers (addresses 100..), indexed by address */
    uint16_t cfg[PLIM_REGMAP_SIZE];
    uint16_t saved[PLIM_REGMAP_SIZE]; /* as last loaded or saved */
    const char *config_path;           /* NULL: no configuration file */
    int config_lost;                   /* file missing or corrupt at start */
    uint32_t tape_gen;                 /* bumped when tape, detector or tracking limits change */
    /* write protection (register write_lock, --read-only) and saves */
    int read_only;              /* every write refused (exception 01) */
    int locked;                 /* write_lock on and not unlocked: status bit locked */
    uint64_t unlocked_until_ns; /* unlocked: locked again at this time */
    uint64_t last_save_ns;      /* the last save, for the 1 s between saves */
    /* active serial settings (what the port was opened with) */
    uint16_t active_slave, active_baud100, active_parity, active_stop;
    /* readings */
    plim_published_t last;       /* the latest frame */
    plim_published_t last_valid; /* the latest valid frame */
    plim_published_t prev_valid; /* the valid frame before it */
    int have_last, have_valid, have_prev;
    int source_ended;
    int have_jump;
    uint64_t last_jump_ns;       /* end of exposure of the last reading that jumped */
    /* counters */
    uint32_t frames, valid_frames, bad_crc, framing_errors, exceptions, requests, clients_dropped,
        jumps;
    uint32_t snapshot_requests; /* command snapshot writes served (snapshot.h) */
} plim_sensor_t;

/* Defaults for every configuration register; counters zero; the port. */
void plim_sensor_init(plim_sensor_t *s, const plim_sensor_port_t *port);

/* Load the configuration file (s->config_path) through the port's store. A
 * missing or corrupt file, or one with a bad value, leaves the defaults and
 * sets config_lost; the reason goes to err. Returns 1 loaded, 0 missing,
 * -1 corrupt or invalid. */
int plim_sensor_load(plim_sensor_t *s, char *err, size_t errlen);

/* Write the configuration registers to the file (atomic). 0 or -1 + err.
 * Takes the lock, but not while the file is written and synced. */
int plim_sensor_save(plim_sensor_t *s, char *err, size_t errlen);

/* Set a configuration register by name as if written over Modbus
 * (validated; command-line overrides). 0, or -1 with err naming the fault. */
int plim_sensor_set(plim_sensor_t *s, const char *name, int64_t value, char *err, size_t errlen);

/* Publish one frame's reading (measurement side). */
void plim_sensor_publish(plim_sensor_t *s, const plim_reading_t *r, uint64_t exposure_end_ns,
                         uint64_t published_ns);

/* Mark the source as ended (the last result stays). */
void plim_sensor_source_ended(plim_sensor_t *s);

/* Fill image[0..PLIM_REGMAP_SIZE-1] with the register map as of now_ns:
 * the measurement block from one reading, the configuration, the counters. */
void plim_sensor_fill(plim_sensor_t *s, uint16_t *image, uint64_t now_ns);

/* Apply a Modbus write of n registers at addr (functions 06 and 16), all
 * or nothing. Returns 0, or the Modbus exception code: 1 (every write with
 * --read-only; while locked, every write but command unlock or lock alone),
 * 2 (an address that is not a writable register, or a multi-word register
 * written in part), 3 (a value out of range, a tape the firmware does not
 * hold, an unknown command), 4 (a save that failed, a preset without a
 * valid reading), 6 (a save within PLIM_SENSOR_SAVE_GAP_NS of the last:
 * busy). The reason goes to err. A save is written and synced without
 * the lock held, so that the measurement side never waits for the store. */
int plim_sensor_write(plim_sensor_t *s, uint16_t addr, uint16_t n, const uint16_t *values,
                      char *err, size_t errlen);

/* At most one save per this long, ns (a save sooner gets exception 06). */
#define PLIM_SENSOR_SAVE_GAP_NS 1000000000u

/* After the start-up configuration (the file, the command line): locked
 * when register write_lock is on. */
void plim_sensor_start_locked(plim_sensor_t *s);

/* The tape, detector and tracking settings, for the measurement side
 * (under lock): what plim_measure_init() takes. gen changes whenever one
 * of them does. */
typedef struct plim_sensor_tape {
    unsigned degree;
    uint32_t id;
    uint32_t pitch_um;
    uint32_t min_bits;
    uint32_t integrity; /* -log2 of the false-reading bound */
    plim_track_config_t track;
    uint32_t gen;
} plim_sensor_tape_t;
void plim_sensor_tape(plim_sensor_t *s, plim_sensor_tape_t *t);

/* Bump a counter (bus side): PLIM_REG_BAD_CRC, _FRAMING_ERRORS, _EXCEPTIONS,
 * _REQUESTS, _CLIENTS_DROPPED. */
void plim_sensor_count(plim_sensor_t *s, uint16_t counter_reg);

#endif /* PLIM_DEVICE_SENSOR_H */
