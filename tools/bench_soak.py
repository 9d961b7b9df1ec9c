#!/usr/bin/env python3
"""bench_soak.py - plim-sensor soak: a million profiles under continuous polling.

plim-sensor reads a file of rendered envelope profiles over and over
(--source profiles:FILE --loop) at --rate frames per second and serves
Modbus TCP; a pymodbus client polls registers 0..45 without pause the whole
time. Recorded at the start and at the end of the run: the sensor's resident
memory (VmRSS from /proc) and the latency register's percentiles over the
polls of that window. The run passes when every poll was answered, resident
memory did not grow (by more than 64 KiB, page-granular noise), and the end
window's p99 latency is within twice the start's plus 100 us.

    bench_soak.py [--frames 1000000] [--rate 10000] [--n 1024] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

import bench_sensor  # tools/: start() runs plim-sensor and waits until it serves

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLIM = os.path.join(ROOT, ".venv", "bin", "plim")
WINDOW = 50000  # frames at each end


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return int(re.search(r"VmRSS:\s+(\d+) kB", f.read()).group(1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--rate", type=float, default=10000.0)
    ap.add_argument("--n", type=int, default=1024, help="samples per profile")
    ap.add_argument("--profiles", type=int, default=1000, help="distinct profiles in the file")
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    from pymodbus.client import ModbusTcpClient

    tmp = tempfile.mkdtemp(prefix="plim-soak-")
    prof = os.path.join(tmp, "profiles.txt")
    subprocess.run([PLIM, "render", "-o", prof, "--count", str(a.profiles), "--seed", "11",
                    "--n", str(a.n)], check=True, capture_output=True)
    p, logname, port = bench_sensor.start(["--tcp", "127.0.0.1:0", "--source", f"profiles:{prof}",
                                           "--loop", "--rate", str(a.rate)], tmp)
    client = ModbusTcpClient("127.0.0.1", port=port, timeout=1, retries=0)
    client.connect()
    polls = misses = 0
    start_lat, end_lat = [], []
    samples = []  # (frames, rss KiB, time)
    last_frames = 0
    stop = threading.Event()

    def sample_rss():
        while not stop.is_set():
            try:
                samples.append((last_frames, rss_kib(p.pid), time.monotonic()))
            except (OSError, AttributeError):
                pass
            stop.wait(1.0)

    th = threading.Thread(target=sample_rss, daemon=True)
    th.start()
    t0 = time.monotonic()
    valid = 0
    while last_frames < a.frames:
        r = client.read_holding_registers(0, count=46, device_id=1)
        polls += 1
        if r.isError():
            misses += 1
            continue
        w = r.registers
        last_frames = (w[20] << 16) | w[21]
        valid = (w[22] << 16) | w[23]
        lat = w[18]
        if last_frames <= WINDOW:
            start_lat.append(lat)
        elif last_frames >= a.frames - WINDOW:
            end_lat.append(lat)
        if p.poll() is not None:
            sys.exit("bench_soak: plim-sensor exited: " + open(logname).read())
    wall = time.monotonic() - t0
    stop.set()
    th.join()
    client.close()
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=10)
    summary = re.search(r"stopping; .*", open(logname).read())
    early = [s for s in samples if s[0] >= 10000][:3]
    rss_start = max(s[1] for s in early) if early else samples[0][1]
    rss_end = samples[-1][1]

    def pct(v):
        v = np.array(v)
        return {"polls": int(len(v)), "p50_us": float(np.percentile(v, 50)),
                "p99_us": float(np.percentile(v, 99)), "max_us": int(v.max())}

    out = {"frames": last_frames, "valid_frames": valid, "wall_s": wall, "polls": polls,
           "misses": misses, "rss_start_kib": rss_start, "rss_end_kib": rss_end,
           "latency_start": pct(start_lat), "latency_end": pct(end_lat),
           "sensor": summary.group(0) if summary else None,
           "rss_samples": [(f, r) for f, r, _ in samples[:: max(1, len(samples) // 20)]]}
    print(f"soak: {last_frames} frames of {a.n} samples in {wall:.0f} s ({last_frames / wall:.0f} "
          f"frames/s), valid {100.0 * valid / max(1, last_frames):.1f} %; {polls} polls, "
          f"{misses} without a good reply")
    print("| window | polls | latency p50 us | p99 us | max us | VmRSS KiB |")
    print("|---|---:|---:|---:|---:|---:|")
    print(f"| first {WINDOW} frames | {out['latency_start']['polls']} | "
          f"{out['latency_start']['p50_us']:.0f} | {out['latency_start']['p99_us']:.0f} | "
          f"{out['latency_start']['max_us']} | {rss_start} |")
    print(f"| last {WINDOW} frames | {out['latency_end']['polls']} | "
          f"{out['latency_end']['p50_us']:.0f} | {out['latency_end']['p99_us']:.0f} | "
          f"{out['latency_end']['max_us']} | {rss_end} |")
    if summary:
        print(summary.group(0))
    ok = (misses == 0 and rss_end - rss_start <= 64 and
          out["latency_end"]["p99_us"] <= 2 * out["latency_start"]["p99_us"] + 100)
    print(f"soak: {'passed' if ok else 'FAILED'} (no missed poll, no memory growth, steady latency)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
