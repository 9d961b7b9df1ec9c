#!/usr/bin/env python3
"""bench_sensor.py - plim-sensor's latency and Modbus round trip (make bench).

1. Latency, end of exposure to registers updated, as plim-sensor measures
   it for every frame (it prints median, p99 and max when it stops):
   rendered profiles (profiles:FILE, envelope draws) at N = 256, 1024 and
   4096 samples, rendered camera frames (frames:DIR, 1024 x 96 px, through
   the frame stage), and the simulated axis. The file sources stamp the end
   of exposure when the frame is in memory (the line parsed, the PGM read),
   so the figure covers the frame stage, the detector and the register
   update; the simulated axis stamps the scheduled end of exposure and then
   renders, so its figure also holds the rendering.
2. Modbus round trip seen by a pymodbus client: one read of registers 0..45,
   over TCP on loopback and over RTU on a socat pty pair at 115200 baud.

Goal (docs/sensor.md): latency <= 2 ms at N = 1024 on the host build.

    bench_sensor.py [--seconds S] [--polls N] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SENSOR = os.path.join(ROOT, "build", "bin", "plim-sensor")
PLIM = os.path.join(ROOT, ".venv", "bin", "plim")
GOAL_US = 2000.0


def start(args, tmp):
    log = open(os.path.join(tmp, f"sensor-{time.monotonic_ns()}.log"), "w+")
    p = subprocess.Popen([SENSOR, *args], stdout=subprocess.DEVNULL, stderr=log)
    deadline = time.monotonic() + 10
    while True:
        text = open(log.name).read()
        m = re.search(r"(RTU on|listening on \S+:(\d+))", text)
        if m:
            return p, log.name, (int(m.group(2)) if m.group(2) else None)
        if p.poll() is not None or time.monotonic() > deadline:
            sys.exit(f"bench_sensor: plim-sensor did not start: {text}")
        time.sleep(0.02)


def stop(p, log):
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=10)
    text = open(log).read()
    m = re.search(r"(\d+) frames, latency .*: median (\d+) us, p99 (\d+) us, max (\d+) us", text)
    if not m:
        sys.exit(f"bench_sensor: no latency line from plim-sensor: {text}")
    return dict(zip(("frames", "median_us", "p99_us", "max_us"), map(int, m.groups())))


def latency(source, rate, seconds, tmp):
    from pymodbus.client import ModbusTcpClient
    p, log, port = start(["--tcp", "127.0.0.1:0", "--source", source, "--rate", str(rate)], tmp)
    time.sleep(seconds)
    c = ModbusTcpClient("127.0.0.1", port=port, timeout=1, retries=0)
    c.connect()
    w = c.read_holding_registers(20, count=4, device_id=1).registers
    c.close()
    r = stop(p, log)
    r["valid_pct"] = 100.0 * ((w[2] << 16) | w[3]) / max(1, (w[0] << 16) | w[1])
    return r


def round_trip(client, polls):
    t = []
    for _ in range(polls):
        t0 = time.perf_counter()
        r = client.read_holding_registers(0, count=46, device_id=1)
        t.append(time.perf_counter() - t0)
        if r.isError():
            sys.exit(f"bench_sensor: poll failed: {r}")
    t = np.array(t) * 1e6
    return {"polls": polls, "median_us": float(np.median(t)), "p99_us": float(np.percentile(t, 99))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="per latency run (default 4)")
    ap.add_argument("--polls", type=int, default=2000, help="per round-trip run (default 2000)")
    ap.add_argument("--json", help="write the figures here too")
    a = ap.parse_args(argv)
    from pymodbus.client import ModbusSerialClient, ModbusTcpClient

    tmp = tempfile.mkdtemp(prefix="plim-bench-sensor-")
    out = {"latency": [], "round_trip": []}
    try:
        for n, ppb in ((256, 3.0), (1024, 5.0), (4096, 8.0)):
            prof = os.path.join(tmp, f"p{n}.txt")
            subprocess.run([PLIM, "render", "-o", prof, "--count", str(int(200 * a.seconds)),
                            "--seed", "5", "--n", str(n), "--ppb", str(ppb)], check=True,
                           capture_output=True)
            r = latency(f"profiles:{prof}", 200, a.seconds + 0.5, tmp)
            r["source"] = f"profiles, N = {n}, {ppb:g} px/bit, envelope draws, 200 frames/s"
            r["n"] = n
            out["latency"].append(r)
        r = latency("sim:n=1024,ppb=5,start_mm=20000,amp_mm=100,period_s=5", 200, a.seconds, tmp)
        r["source"] = ("simulated axis, N = 1024, 200 frames/s (includes rendering the "
                       "profile after its exposure, as a camera's readout)")
        r["n"] = -1
        out["latency"].append(r)
        frames = os.path.join(tmp, "frames")
        subprocess.run([PLIM, "render", "--frames", "-o", frames, "--count", "20", "--seed", "7",
                        "--width", "1024", "--height", "96", "--nominal"], check=True,
                       capture_output=True)
        r = latency(f"frames:{frames}", 100, a.seconds, tmp)
        r["source"] = "PGM frames 1024 x 96 px (frame stage + detector), 100 frames/s"
        r["n"] = 1024
        out["latency"].append(r)

        p, log, port = start(["--tcp", "127.0.0.1:0", "--source", "sim", "--rate", "200"], tmp)
        c = ModbusTcpClient("127.0.0.1", port=port, timeout=1, retries=0)
        c.connect()
        r = round_trip(c, a.polls)
        r["link"] = "Modbus TCP, loopback"
        out["round_trip"].append(r)
        c.close()
        stop(p, log)

        if shutil.which("socat"):
            ta, tb = os.path.join(tmp, "ttyA"), os.path.join(tmp, "ttyB")
            so = subprocess.Popen(["socat", f"pty,rawer,link={ta}", f"pty,rawer,link={tb}"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            while not os.path.exists(tb):
                time.sleep(0.01)
            p, log, _ = start(["--port", ta, "--baud", "115200", "--parity", "N", "--source",
                               "sim", "--rate", "200"], tmp)
            c = ModbusSerialClient(tb, baudrate=115200, parity="N", timeout=0.5, retries=0)
            c.connect()
            r = round_trip(c, a.polls)
            r["link"] = "Modbus RTU, socat pty pair, 115200 baud (a pty does not pace bytes)"
            out["round_trip"].append(r)
            c.close()
            stop(p, log)
            so.terminate()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print("plim-sensor latency, end of exposure to registers updated (plim-sensor's own count)")
    print("| source | frames | valid | median us | p99 us | max us |")
    print("|---|---:|---:|---:|---:|---:|")
    for r in out["latency"]:
        print(f"| {r['source']} | {r['frames']} | {r['valid_pct']:.1f} % | {r['median_us']} | "
              f"{r['p99_us']} | {r['max_us']} |")
    print()
    print("Modbus round trip, one read of registers 0..45 (pymodbus client)")
    print("| link | polls | median us | p99 us |")
    print("|---|---:|---:|---:|")
    for r in out["round_trip"]:
        print(f"| {r['link']} | {r['polls']} | {r['median_us']:.0f} | {r['p99_us']:.0f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    at1024 = [r for r in out["latency"] if r["n"] == 1024][0]
    ok = at1024["p99_us"] <= GOAL_US
    print(f"\nlatency goal (<= {GOAL_US:.0f} us at N = 1024): "
          f"{'met' if ok else 'NOT met'} (p99 {at1024['p99_us']} us)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
