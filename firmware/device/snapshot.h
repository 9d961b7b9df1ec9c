/*
 * snapshot.h - diagnostics over the bus: one frame frozen as registers
 * (the snapshot block, docs/registers.md "Snapshot block"). Device layer:
 * integers only, no heap, no OS; the caller gives the block's registers
 * and the lock is the sensor port's (sensor.h).
 *
 * Sides: a master's command snapshot (plim_sensor_write(), the sensor's
 * write rules) counts a request in the sensor state; the measurement side
 * asks plim_snapshot_due() before it publishes each frame and, when it
 * says so, gathers that frame's profile, the detector's view of it
 * (plim_det_run_view()) and, for a camera frame, a thumbnail
 * (plim_snapshot_thumbnail()), then stores them with plim_snapshot_store();
 * the bus side serves reads of the block with plim_snapshot_read(). The
 * store and the read each take the lock once: a read never sees half a
 * snapshot, and a reader tells snapshots apart by snap_seq.
 */
#ifndef PLIM_DEVICE_SNAPSHOT_H
#define PLIM_DEVICE_SNAPSHOT_H

#include <stddef.h>
#include <stdint.h>

#include "measure.h"
#include "plim/detect.h"
#include "plim_registers.h"
#include "sensor.h"

#define PLIM_SNAP_LAYOUT 1u
#define PLIM_SNAP_EDGE_REGS 3u /* per transition: position (i32, px Q16), flags */
#define PLIM_SNAP_CELL_REGS 3u /* per cell: left boundary (i32, px Q16), flags */

/* Registers of a block with room for `profile` samples, `edges`
 * transitions, `cells` cells and a thumbnail of `thumb_px` pixels. */
#define PLIM_SNAP_REGS(profile, edges, cells, thumb_px)                                   \
    ((size_t)PLIM_SNAP_HEADER + (size_t)(profile) + PLIM_SNAP_EDGE_REGS * (size_t)(edges) + \
     PLIM_SNAP_CELL_REGS * (size_t)(cells) + ((size_t)(thumb_px) + 1u) / 2u)

/* The full-resolution block for profiles up to PLIM_DET_MAX_SAMPLES and a
 * thumbnail of up to PLIM_SNAP_THUMB_W x PLIM_SNAP_THUMB_H: 17,560
 * registers (35,120 bytes). */
#define PLIM_SNAP_THUMB_W 128u
#define PLIM_SNAP_THUMB_H 64u
#define PLIM_SNAP_FULL_REGS                                                              \
    PLIM_SNAP_REGS(PLIM_DET_MAX_SAMPLES, PLIM_DET_MAX_EDGES(PLIM_DET_MAX_SAMPLES),       \
                   PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES), PLIM_SNAP_THUMB_W * PLIM_SNAP_THUMB_H)

typedef struct plim_snapshot {
    uint16_t *regs;     /* the caller's block: regs[i] is address PLIM_SNAP_BASE + i */
    uint32_t size;      /* registers in it */
    uint32_t profile_cap, edge_cap, cell_cap, thumb_cap; /* section capacities */
    uint32_t served;    /* the request count the block answers */
    uint32_t taking;    /* the request count the snapshot being gathered answers */
    uint32_t seq;       /* snap_seq */
} plim_snapshot_t;

/* Lay out a block of `size` registers (at least PLIM_SNAP_REGS() of the
 * capacities) in the caller's `regs`: profile_cap samples (1..65535; a
 * longer profile is decimated), edge_cap transitions, cell_cap cells,
 * thumb_cap thumbnail pixels (0: none). 0, or -1 when it does not fit
 * (the block must also end below address 65536). */
int plim_snapshot_init(plim_snapshot_t *sn, uint16_t *regs, size_t size, uint32_t profile_cap,
                       uint32_t edge_cap, uint32_t cell_cap, uint32_t thumb_cap);

/* Measurement side, before a frame is published: 1 when a request waits
 * (that frame, published after the request, is to be frozen), else 0. */
int plim_snapshot_due(plim_snapshot_t *sn, plim_sensor_t *s);

/* One frozen frame, as the measurement side gathered it. */
typedef struct plim_snap_frame {
    const plim_reading_t *reading;   /* as published */
    const uint16_t *profile;         /* the profile the detector saw (NULL: none) */
    uint32_t n;                      /* its samples */
    const plim_det_result_t *view_res; /* plim_det_run_view() of it (NULL: not run) */
    const plim_det_view_t *view;
    uint32_t frame_w, frame_h;       /* the frame (h 1: a line profile) */
    const plim_frame_info_t *band;   /* frames: the frame stage's band (NULL: none) */
    const uint8_t *thumb;            /* thumb_w x thumb_h pixels, row-major (NULL: none) */
    uint32_t thumb_w, thumb_h, thumb_step;
} plim_snap_frame_t;

/* Store a frozen frame as the answer to the request plim_snapshot_due()
 * found (under the lock: the block changes at once). */
void plim_snapshot_store(plim_snapshot_t *sn, plim_sensor_t *s, const plim_snap_frame_t *f);

/* Bus side: n registers from address addr into out. 0, or the Modbus
 * exception: 2 when [addr, addr + n) is not inside the block. */
int plim_snapshot_read(plim_snapshot_t *sn, plim_sensor_t *s, uint16_t addr, uint16_t n,
                       uint16_t *out);

/* 1 when address addr lies in the block. */
int plim_snapshot_holds(const plim_snapshot_t *sn, uint32_t addr);

/* A thumbnail of a frame (h rows of w samples, bytes_per_px 1 or 2, stride
 * bytes) within max_w x max_h: the smallest step s >= 1 that fits both,
 * each pixel the mean of an s x s block (2-byte samples scaled by the
 * frame's largest sample to 0..255). out gets *tw x *th pixels; *step s.
 * 0, or -1 (bad arguments: out gets nothing). */
int plim_snapshot_thumbnail(const void *pixels, uint32_t bytes_per_px, uint32_t w, uint32_t h,
                            size_t stride, uint32_t max_w, uint32_t max_h, uint8_t *out,
                            uint32_t *tw, uint32_t *th, uint32_t *step);

#endif /* PLIM_DEVICE_SNAPSHOT_H */
