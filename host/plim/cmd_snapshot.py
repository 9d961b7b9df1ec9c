"""``plim snapshot``: one frame as plim-sensor's detector saw it, over Modbus.

    plim snapshot TARGET [--out snap.json] [--no-request]

asks the sensor for a snapshot (command snapshot: the next frame it
measures, frozen) and reads the snapshot block (addresses 1000..,
docs/registers.md "Snapshot block") with function 03: the profile, the
transitions, the bit cells, the grid, the offset decoded, the reading, and
for a camera frame a thumbnail and the band. It writes them as one JSON
object (plim.snapshot.fetch(): its keys) to --out, or to standard output,
and a summary line to standard error.

TARGET is a serial device (Modbus RTU: --baud, --parity, --stop) or
tcp:HOST:PORT, as for plim read. Exit status 0, 1 when a request failed
or the sensor refused it (exception 01: --read-only, or write_lock on and
locked: plim config set TARGET command=unlock first), 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import TextIO

from . import snapshot as sn
from .argtypes import float_arg as _float
from .cmd_modbus import _connect, _link_args
from .modbus import ModbusError, ModbusUsageError, exception_text

__all__ = ["register", "cmd_snapshot"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "snapshot", help="freeze one frame on a plim-sensor and read it (profile, edges, "
                         "cells, grid, thumbnail) as JSON",
        description=__doc__.split("\n\n", 2)[2].split("\n\nTARGET")[0],
        epilog=__doc__.split("\n\n")[-1], formatter_class=argparse.RawDescriptionHelpFormatter)
    _link_args(p)
    p.add_argument("--out", metavar="FILE", help="write the JSON here (default: standard output)")
    p.add_argument("--force", action="store_true", help="write over an existing --out FILE")
    p.add_argument("--no-request", dest="ask", action="store_false",
                   help="read the snapshot the sensor holds, without asking for a new one")
    p.add_argument("--wait", type=_float, default=10.0,
                   help="seconds to wait for the sensor to take the frame (default 10)")
    p.set_defaults(func=cmd_snapshot)


def cmd_snapshot(args, out: TextIO) -> int:
    if args.out and os.path.exists(args.out) and not args.force:
        raise ModbusUsageError(f"{args.out} exists (--force writes over it)")
    with _connect(args) as sensor:
        sensor.open()
        t0 = time.monotonic()
        try:
            snap = sn.fetch(sensor._client, sensor.slave, ask=args.ask, timeout=args.wait)
        except sn.SnapshotError as e:
            if e.code is not None:
                raise ModbusError(f"{exception_text(e.code)} {e.what} (slave {sensor.slave} on "
                                  f"{sensor.link})", code=e.code) from None
            raise ModbusError(f"{e} (slave {sensor.slave} on {sensor.link})") from None
        took = time.monotonic() - t0
    text = json.dumps(snap, separators=(",", ":")) + "\n"
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    else:
        out.write(text)
    print(f"plim snapshot: frame {snap['frame']}, {snap['status']}, n {snap['n']} "
          f"(decimation {snap['decimation']}), {len(snap['edges'])} edges, "
          f"{len(snap['cells'])} cells, snapshot {snap['snap_seq']}: {snap['reads']} requests "
          f"in {took:.3f} s", file=sys.stderr)
    return 0
