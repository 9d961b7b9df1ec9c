"""The sensor's snapshot over the bus: one frame as the detector saw it.

plim-sensor freezes, on command snapshot, the next frame it measures and
serves it as the snapshot block (docs/registers.md, "Snapshot block"):
addresses 1000.., read with function 03 like the map. :func:`fetch` asks
for one and reads it::

    from pymodbus.client import ModbusTcpClient
    c = ModbusTcpClient("127.0.0.1", port=1502); c.connect()
    snap = fetch(c, device_id=1)      # a dict, JSON-serialisable

The dict's keys (a web page plots them; new keys may come, these stay):

* frame, t_us: the source's frame number and its end of exposure (us);
* status (the name of error_code), error_code, valid, position_mm (the
  tape coordinate of the reading published for the frame, None unless
  valid), sigma_um, tracking, reverse;
* n, decimation, profile (ints: each the mean of `decimation` samples);
* edges (sample positions, float px), edge_flags (dicts: x, dropped,
  rising); cells (dicts: x0, x1 in sample coordinates, bit, erased, error,
  expected); grid (ppb, phase: the fraction of a bit at the reference point
  N/2, g_ref, gfirst); window (offset: the tape bit of the first cell, None
  when nothing was decoded; bits; reverse); evidence (-log2 of the
  false-reading bound: bits of evidence, larger is stronger), false_log2,
  quality, view_status (the detector's status for the frozen profile: the
  edges, cells and grid are that decode's, a cold one);
* thumbnail (None, or w, h, step, pixels row-major 0..255), band (None, or
  y_px at the frame centre column, tan, angle_deg, lateral_px, rows, and
  the same line in thumbnail pixels: thumb_y, thumb_x);
* snap_seq, requests, frame_w, frame_h, reads (requests the fetch took).

The header is read before and after the sections: a snapshot that changed
meanwhile (another master's request) is read again.
"""

from __future__ import annotations

import time
from typing import Dict, List, Optional

from .registers import (BY_NAME, SNAP_BASE, SNAP_BY_NAME, SNAP_FLAGS_CANDIDATE,
                        SNAP_FLAGS_DECODED, SNAP_FLAGS_FRAME, SNAP_FLAGS_REVERSE,
                        SNAP_FLAGS_TRACKING, SNAP_FLAGS_TRUNCATED, SNAP_FLAGS_VALID,
                        SNAP_FLAGS_VIEW_REVERSE, SNAP_HEADER)

__all__ = ["SnapshotError", "COMMAND_SNAPSHOT", "MAX_READ", "request", "read_header",
           "read_regs", "decode", "fetch", "sections"]

#: the value of register command that asks for a snapshot
COMMAND_SNAPSHOT = {n: v for v, n in BY_NAME["command"].names}["snapshot"]
COMMAND_ADDR = BY_NAME["command"].addr
#: registers per request (function 03)
MAX_READ = 125

_STATUS_NAMES = {v: n for v, n in BY_NAME["error_code"].names}
_STATES = {v: n for v, n in SNAP_BY_NAME["snap_state"].names}


class SnapshotError(Exception):
    """The sensor refused a request (exception reply: .code) or gave none
    (.lost: the connection was closed or reset under it)."""

    def __init__(self, msg: str, code: Optional[int] = None, what: str = "",
                 lost: bool = False):
        super().__init__(msg)
        self.code = code
        self.what = what
        self.lost = lost


def _call(what: str, fn, *args, **kw):
    """One request: its reply, or SnapshotError (none, an exception reply,
    the connection lost)."""
    from pymodbus.exceptions import ConnectionException, ModbusException
    try:
        rsp = fn(*args, **kw)
    except ConnectionException as e:
        raise SnapshotError(f"lost the connection ({what}): {e}", what=what, lost=True) from None
    except OSError as e:  # the peer reset or closed the link
        raise SnapshotError(f"lost the connection ({what}): {e.strerror or e}", what=what,
                            lost=True) from None
    except ModbusException as e:
        raise SnapshotError(f"no reply ({what}): {e}", what=what) from None
    if rsp is None:
        raise SnapshotError(f"no reply ({what})", what=what)
    if rsp.isError():
        code = getattr(rsp, "exception_code", None)
        raise SnapshotError(f"exception {code:02X} ({what})", code=code, what=what)
    return rsp


def read_regs(client, device_id: int, addr: int, count: int) -> List[int]:
    """count registers from addr, in requests of at most MAX_READ (function 03)."""
    out: List[int] = []
    while count > 0:
        q = min(count, MAX_READ)
        rsp = _call(f"reading registers {addr}..{addr + q - 1}", client.read_holding_registers,
                    addr, count=q, device_id=device_id)
        out.extend(rsp.registers[:q])
        addr += q
        count -= q
    return out


def _value(words: List[int], name: str) -> int:
    reg = SNAP_BY_NAME[name]
    at = reg.addr - SNAP_BASE
    v = 0
    for w in words[at:at + reg.words]:
        v = (v << 16) | w
    if reg.signed and v >> (16 * reg.words - 1):
        v -= 1 << (16 * reg.words)
    return v


def header(words: List[int]) -> Dict[str, int]:
    """The header registers by name (without the snap_ prefix), raw."""
    return {name[5:]: _value(words, name) for name in SNAP_BY_NAME}


def read_header(client, device_id: int) -> Dict[str, int]:
    """The header (one request), raw values by name."""
    return header(read_regs(client, device_id, SNAP_BASE, SNAP_HEADER))


def request(client, device_id: int) -> None:
    """Write command snapshot (function 06). SnapshotError with .code 1 when
    the sensor refuses it (--read-only, or write_lock on and locked)."""
    _call(f"writing command snapshot, register {COMMAND_ADDR}", client.write_register,
          COMMAND_ADDR, COMMAND_SNAPSHOT, device_id=device_id)


def sections(h: Dict[str, int]) -> List[tuple]:
    """(name, addr, count) of what the header says the snapshot holds."""
    tw, th = h["thumb_w"], h["thumb_h"]
    return [("profile", h["profile_addr"], h["profile_len"]),
            ("edges", h["edges_addr"], 3 * h["edges_count"]),
            ("cells", h["cells_addr"], 3 * h["cells_count"]),
            ("thumb", h["thumb_addr"], (tw * th + 1) // 2)]


def _i32(hi: int, lo: int) -> int:
    v = (hi << 16) | lo
    return v - (1 << 32) if v & 0x80000000 else v


def decode(h: Dict[str, int], body: Dict[str, List[int]]) -> dict:
    """The dict of fetch() from a header (read_header) and the sections'
    words by name (profile, edges, cells, thumb)."""
    flags = h["flags"]
    valid = bool(flags & SNAP_FLAGS_VALID)
    decoded = bool(flags & SNAP_FLAGS_DECODED)
    e = body.get("edges", [])
    edges = [_i32(e[i], e[i + 1]) / 65536.0 for i in range(0, len(e) - 2, 3)]
    edge_flags = [{"x": _i32(e[i], e[i + 1]) / 65536.0, "dropped": bool(e[i + 2] & 1),
                   "rising": bool(e[i + 2] & 2)} for i in range(0, len(e) - 2, 3)]
    c = body.get("cells", [])
    bounds = [_i32(c[i], c[i + 1]) / 65536.0 for i in range(0, len(c) - 2, 3)]
    bounds.append(h["cells_end"] / 65536.0)
    cells = []
    for j, i in enumerate(range(0, len(c) - 2, 3)):
        f = c[i + 2]
        cells.append({"x0": bounds[j], "x1": bounds[j + 1], "bit": f & 1,
                      "erased": bool(f & 2), "error": bool(f & 4),
                      "expected": (f >> 3) & 1 if decoded else None})
    thumbnail = None
    if h["thumb_w"] and h["thumb_h"]:
        px: List[int] = []
        for w in body.get("thumb", []):
            px += [w >> 8, w & 0xFF]
        npx = h["thumb_w"] * h["thumb_h"]
        thumbnail = {"w": h["thumb_w"], "h": h["thumb_h"], "step": h["thumb_step"],
                     "pixels": px[:npx]}
    band = None
    is_frame = bool(flags & SNAP_FLAGS_FRAME)
    if is_frame and h["band_rows"]:
        y = h["band_y_q16"] / 65536.0
        tan = h["band_tan_q16"] / 65536.0
        step = h["thumb_step"] or 1
        band = {"y_px": y, "x_px": h["frame_w"] / 2.0, "tan": tan,
                "angle_deg": h["angle_mdeg"] / 1000.0, "lateral_px": h["lateral_q16"] / 65536.0,
                "rows": h["band_rows"], "thumb_x": h["frame_w"] / 2.0 / step,
                "thumb_y": y / step}
    g_ref = h["g_ref_q16"] / 65536.0
    return {
        "snap_seq": h["seq"],
        "requests": h["requests"],
        "frame": h["frame"],
        "t_us": h["timestamp"],
        "status": _STATUS_NAMES.get(h["error_code"], str(h["error_code"])),
        "error_code": h["error_code"],
        "valid": valid,
        "position_mm": h["position_nm"] / 1e6 if valid else None,
        "candidate_mm": h["position_nm"] / 1e6 if flags & SNAP_FLAGS_CANDIDATE else None,
        "sigma_um": h["sigma_nm"] / 1000.0 if valid else None,
        "tracking": bool(flags & SNAP_FLAGS_TRACKING),
        "reverse": bool(flags & SNAP_FLAGS_REVERSE),
        "truncated": bool(flags & SNAP_FLAGS_TRUNCATED),
        "frame_w": h["frame_w"],
        "frame_h": h["frame_h"],
        "n": h["n"],
        "decimation": h["decimation"],
        "profile": list(body.get("profile", [])),
        "edges": edges,
        "edge_flags": edge_flags,
        "cells": cells,
        "grid": {"ppb": h["ppb_q16"] / 65536.0, "phase": g_ref % 1.0, "g_ref": g_ref,
                 "gfirst": h["gfirst"]},
        "window": {"offset": h["k_first"] if decoded else None, "bits": h["cells_count"],
                   "reverse": bool(flags & SNAP_FLAGS_VIEW_REVERSE)},
        "evidence": -h["false_log2_q16"] / 65536.0,
        "false_log2": h["false_log2_q16"] / 65536.0,
        "quality": h["quality_q16"] / 65536.0,
        "bits": h["bits"],
        "erased": h["erased"],
        "errors": h["errors"],
        "margin": h["margin"],
        "fit_edges": h["fit_edges"],
        "resid_bits": h["resid_q16"] / 65536.0,
        "candidates": h["candidates"],
        "view_status": _STATUS_NAMES.get(h["view_status"], str(h["view_status"])),
        "thumbnail": thumbnail,
        "band": band,
    }


def fetch(client, device_id: int = 1, *, ask: bool = True, timeout: float = 10.0,
          attempts: int = 3) -> dict:
    """Ask for a snapshot (command snapshot; ask=False: read the one the
    block holds) and read it whole: the header, the sections, the header
    again; a snapshot that changed meanwhile is read again (up to attempts
    times). Waits up to timeout s for the sensor to take the frame.
    SnapshotError when it refuses, never answers or never settles."""
    t0 = time.monotonic()
    reads = 0
    before = read_header(client, device_id)
    reads += 1
    if ask:
        request(client, device_id)
        reads += 1
    for _ in range(max(1, attempts)):
        # the event: the block answers the latest request (state ready, a new seq)
        while True:
            h = read_header(client, device_id)
            reads += 1
            fresh = h["seq"] != before["seq"] or not ask
            if h["state"] == 2 and fresh:
                break
            if not ask and h["state"] == 0:
                raise SnapshotError("the sensor holds no snapshot (none requested since start)")
            if time.monotonic() - t0 > timeout:
                raise SnapshotError(f"no snapshot within {timeout:g} s (state "
                                    f"{_STATES.get(h['state'], h['state'])})")
            time.sleep(0.005)
        body = {}
        for name, addr, count in sections(h):
            body[name] = read_regs(client, device_id, addr, count) if count else []
            reads += (count + MAX_READ - 1) // MAX_READ
        after = read_header(client, device_id)
        reads += 1
        if after["seq"] == h["seq"]:
            out = decode(h, body)
            out["reads"] = reads
            return out
        before = {"seq": -1}  # changed while read: take the newer one
    raise SnapshotError(f"the snapshot changed while it was read, {attempts} times")
