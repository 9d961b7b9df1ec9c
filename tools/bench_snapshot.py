#!/usr/bin/env python3
"""bench_snapshot.py - how long reading a whole snapshot takes
(docs/sensor.md, "Snapshot"), over Modbus RTU and TCP.

For each link the real plim-sensor runs on the simulated axis (line
profiles of --n samples, 100 frames/s); plim.snapshot.fetch() with the
real pymodbus client asks for a snapshot and reads it (the header, the
sections in requests of 125 registers, the header again), --repeat times.
Every request is counted with its registers, so for RTU the time on a real
line follows from the bytes: a read of q registers is 8 bytes out and
5 + 2q back, a write 8 and 8; at 11 bits per character (8E1, the sensor's
setting here) that is bits / baud, plus one silence of t3.5 before every
request (3.5 characters; 1750 us above 19200 baud). That is the time of
the line alone (a master that sends each request t3.5 after the last
reply, and a sensor that answers at once); over the socat pty pair, which
does not throttle to the baud rate, the elapsed time is measured as well
(pymodbus and the sensor's own work, no line). TCP: the elapsed time over
loopback.

    bench_snapshot.py [--n 4096] [--repeat 5] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "host"))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import bench_sensor  # noqa: E402  (the one way to start a sensor and wait for it)

from plim import snapshot as snap  # noqa: E402

BITS_PER_CHAR = 11  # start, 8 data, parity, stop


class Counting:
    """A pymodbus client that counts its requests and their registers."""

    def __init__(self, client):
        self.c = client
        self.reads = []   # registers per read
        self.writes = 0

    def read_holding_registers(self, addr, count, device_id):
        self.reads.append(count)
        return self.c.read_holding_registers(addr, count=count, device_id=device_id)

    def write_register(self, addr, value, device_id):
        self.writes += 1
        return self.c.write_register(addr, value, device_id=device_id)

    def line(self, baud):
        """(bytes both ways, seconds on the line at baud)."""
        nbytes = sum(8 + 5 + 2 * q for q in self.reads) + self.writes * 16
        t35 = 3.5 * BITS_PER_CHAR / baud if baud <= 19200 else 0.00175
        requests = len(self.reads) + self.writes
        return nbytes, nbytes * BITS_PER_CHAR / baud + requests * t35


def run(client, repeat, baud=None):
    rows = []
    for _ in range(repeat):
        cc = Counting(client)
        t0 = time.monotonic()
        s = snap.fetch(cc, 1)
        elapsed = time.monotonic() - t0
        row = {"requests": len(cc.reads) + cc.writes, "registers": sum(cc.reads),
               "elapsed_s": elapsed, "n": s["n"], "edges": len(s["edges"]),
               "cells": len(s["cells"])}
        if baud:
            row["bytes"], row["line_s"] = cc.line(baud)
        rows.append(row)
    out = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    out["elapsed_max_s"] = max(r["elapsed_s"] for r in rows)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4096, help="profile samples (default 4096)")
    ap.add_argument("--repeat", type=int, default=5, help="snapshots per link (default 5)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args(argv)
    from pymodbus.client import ModbusSerialClient, ModbusTcpClient
    source = f"sim:n={a.n},ppb=5"
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for baud in (19200, 115200):
            pa, pb = os.path.join(tmp, "a"), os.path.join(tmp, "b")
            socat = subprocess.Popen(["socat", f"pty,rawer,link={pa}", f"pty,rawer,link={pb}"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            while not (os.path.exists(pa) and os.path.exists(pb)):
                time.sleep(0.01)
            # the sensor at 8E1; the master's end at N: a pty refuses E on both ends
            p, log, _ = bench_sensor.start(["--port", pa, "--baud", str(baud), "--parity", "E",
                                            "--source", source, "--rate", "100"], tmp)
            c = ModbusSerialClient(pb, baudrate=baud, parity="N", stopbits=1, timeout=1.0,
                                   retries=0)
            c.connect()
            try:
                results[f"rtu_{baud}"] = run(c, a.repeat, baud)
            finally:
                c.close()
                p.send_signal(signal.SIGTERM)
                p.wait(timeout=10)
                socat.terminate()
                socat.wait(5)
        p, log, port = bench_sensor.start(["--tcp", "127.0.0.1:0", "--source", source,
                                           "--rate", "100"], tmp)
        c = ModbusTcpClient("127.0.0.1", port=port, timeout=1.0, retries=0)
        c.connect()
        try:
            results["tcp"] = run(c, a.repeat)
        finally:
            c.close()
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=10)
    print(f"snapshot of a {a.n}-sample profile, median of {a.repeat}:")
    print("| link | requests | registers | bytes | on the line (8E1) | elapsed (pty / loopback) |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in results.items():
        line = f"{r['line_s']:.2f} s" if "line_s" in r else "-"
        nbytes = f"{r['bytes']:.0f}" if "bytes" in r else "-"
        print(f"| {name.replace('_', ' ')} | {r['requests']:.0f} | {r['registers']:.0f} | "
              f"{nbytes} | {line} | {r['elapsed_s'] * 1000:.0f} ms (max "
              f"{r['elapsed_max_s'] * 1000:.0f}) |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"n": a.n, "repeat": a.repeat, "links": results}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
