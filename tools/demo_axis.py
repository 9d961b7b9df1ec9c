#!/usr/bin/env python3
"""demo_axis.py - the README's main job: the simulated axis, end to end.

plim-sensor runs the built-in simulated axis (a tape moving back and forth
under the camera, rendered honestly: pixel integration, blur, noise) and
serves Modbus RTU on one end of a virtual serial line (a socat pty pair);
the host tools (plim.modbus, the code behind `plim read` and `plim monitor`)
poll it on the other end, as a PLC would. Each reading's latched frame
number gives the true position (plim.simaxis), so the error of every
reading is known.

    demo_axis.py [--polls N] [--interval S] [--sim K=V,...]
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
RATE = 100.0
SIM = "n=1024,ppb=5.5,start_mm=12000,amp_mm=250,period_s=6,cnr=40,blur=0.3,exposure_us=300"
# A small dirty view (36 bits, dirt fixed on the tape over 12 % of it): a
# cold decode rarely proves where it is among every offset of the tape,
# a tracked one (docs/tracking.md) does among the few the motion allows.
SMALL = "n=256,ppb=7,start_mm=30000,amp_mm=250,period_s=6,cnr=40,blur=0.3,exposure_us=300,dirt=0.12"
SMALL_RATE = 200.0


def wait_for(path: str, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + 5
    while not os.path.exists(path):
        if proc.poll() is not None or time.monotonic() > deadline:
            sys.exit(f"demo: {what} did not start")
        time.sleep(0.01)


def start_sensor(cmd: list, tmp: str, log_name: str, procs: list, ready: str):
    """Start plim-sensor (CMD, shown with paths made short), its standard
    error into TMP/LOG_NAME, added to PROCS; wait up to 10 s for the regular
    expression READY in that log. Returns (the match or None, the log)."""
    print("   $ " + " ".join(os.path.relpath(c, ROOT) if c.startswith(ROOT) else c
                             for c in cmd).replace(tmp + "/", "$TMP/"))
    log = open(os.path.join(tmp, log_name), "w+")
    sensor = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log)
    procs.append(sensor)
    deadline = time.monotonic() + 10
    while True:
        text = open(log.name).read()
        m = re.search(ready, text)
        if m or sensor.poll() is not None or time.monotonic() > deadline:
            return m, text
        time.sleep(0.02)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--polls", type=int, default=300, help="polls of the sensor (default 300)")
    ap.add_argument("--interval", type=float, default=0.02, help="s between polls (default 0.02)")
    ap.add_argument("--sim", default=SIM, help="simulated axis parameters (plim.simaxis)")
    ap.add_argument("--small", default=SMALL,
                    help="the small dirty view for tracking on and off (plim.simaxis)")
    ap.add_argument("--frames", type=int, default=0,
                    help="frames of the small view per setting (default: one cycle of its axis)")
    a = ap.parse_args(argv)
    sys.path.insert(0, os.path.join(ROOT, "host"))
    from plim import modbus, simaxis

    params = simaxis.parse_spec(a.sim)
    if shutil.which("socat") is None:
        sys.exit("demo: socat is missing (make installs it)")
    tmp = tempfile.mkdtemp(prefix="plim-demo-")
    sensor_tty, plc_tty = os.path.join(tmp, "sensor-tty"), os.path.join(tmp, "plc-tty")
    procs = []
    try:
        socat = subprocess.Popen(["socat", f"pty,rawer,link={sensor_tty}",
                                  f"pty,rawer,link={plc_tty}"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        procs.append(socat)
        wait_for(plc_tty, socat, "socat")
        # A pty ignores parity; on this kernel it refuses parity E on both
        # ends at once, so the virtual line runs 8N2 (the Modbus rule for no
        # parity). A real RS-485 line keeps the default 19200 8E1.
        cmd = [SENSOR, "--port", sensor_tty, "--baud", "19200", "--parity", "N", "--stop", "2",
               "--slave", "1", "--source", f"sim:{a.sim}", "--rate", f"{RATE:g}"]
        print("== plim-sensor on the simulated axis, Modbus RTU on a virtual serial line")
        ready, text = start_sensor(cmd, tmp, "sensor.log", procs, r"Modbus RTU on")
        if ready is None:
            sys.exit("demo: plim-sensor did not start:\n" + text)
        print(f"   axis: {params['start_mm']:g} mm +- {params['amp_mm']:g} mm, one cycle in "
              f"{params['period_s']:g} s, {params['n']} px, {params['ppb']:g} px per bit, "
              f"{RATE:g} frames/s")
        print()
        print("== The host tools on the other end of the line (the PLC's side)")
        line = ["--baud", "19200", "--parity", "N", "--stop", "2"]
        for args in (["identify", plc_tty, *line], ["read", plc_tty, *line]):
            print("   $ plim " + " ".join(args).replace(tmp + "/", "$TMP/"))
            out = subprocess.run([PLIM, *args], capture_output=True, text=True, timeout=30)
            if out.returncode != 0:
                sys.exit(f"demo: plim {args[0]} failed: {out.stderr.strip()}")
            if args[0] == "identify":
                ident = json.loads(out.stdout)["device_identification"]
                print(f"   {ident['product_name']}, {ident['product_code']} {ident['revision']}")
            else:
                text = out.stdout.strip()
                print("   " + (text[:300] + (" ..." if len(text) > 300 else "")))
        print()
        print(f"== {a.polls} polls of registers 0..45 (one request each), against the true position")
        print(f"   {'t s':>6} {'frame':>6} {'true mm':>12} {'read mm':>12} {'error um':>9} "
              f"{'quality':>7} {'bits':>5}  status")
        errs, invalid, misses, lat = [], 0, 0, []
        t0 = time.monotonic()
        with modbus.connect(plc_tty, baud=19200, parity="N", stop=2, timeout=0.5) as s:
            for i in range(a.polls):
                try:
                    r = s.read()
                except modbus.ModbusError as e:
                    misses += 1
                    print(f"   poll {i}: {e}")
                    continue
                truth = simaxis.true_position_mm(r["frame"], RATE, params)
                lat.append(r["latency"])
                if r["valid"]:
                    err_um = (r["position"] - truth) * 1000.0
                    errs.append(err_um)
                else:
                    invalid += 1
                if i % max(1, a.polls // 15) == 0:
                    shown = f"{r['position']:12.4f} {err_um:9.2f}" if r["valid"] else \
                        f"{'-':>12} {'-':>9}"
                    print(f"   {time.monotonic() - t0:6.2f} {r['frame']:6d} {truth:12.4f} {shown} "
                          f"{r['quality']:7d} {r['bits']:5d}  {','.join(r['status'])}")
                time.sleep(a.interval)
            last = s.read()
        e = np.abs(np.array(errs)) if errs else np.zeros(1)
        print()
        print("== Error statistics (measured minus true position)")
        print(f"   polls {a.polls}, replies {a.polls - misses}, valid {len(errs)}, "
              f"not valid {invalid}, no reply {misses}")
        if errs:
            print(f"   error: RMS {np.sqrt(np.mean(np.square(errs))):.2f} um, "
                  f"p99 {np.percentile(e, 99):.2f} um, max {e.max():.2f} um, "
                  f"mean {np.mean(errs):+.2f} um  (pitch {params['pitch_um']:g} um)")
        print(f"   latency, end of exposure to registers (register latency): "
              f"median {np.median(lat):.0f} us, max {max(lat):.0f} us")
        print(f"   sensor counters: frames {last['frames']}, valid {last['valid_frames']}, "
              f"bad CRC {last['bad_crc']}, exceptions {last['exceptions']}, "
              f"requests {last['requests']}")
        ok = misses == 0 and errs and e.max() < 0.5 * params["pitch_um"]
        print()
        ok = tracking_part(a, tmp, procs) and ok
        return 0 if ok else 1
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
        shutil.rmtree(tmp, ignore_errors=True)


def tracking_part(a, tmp: str, procs: list) -> bool:
    """A second plim-sensor, Modbus TCP on a free local port, on a small
    dirty view: availability (valid frames of all frames, from the sensor's
    own counters) with tracking on, then off (register 119): each over one
    whole cycle of the axis, so that both see the same stretch of tape."""
    from plim import modbus, simaxis

    p = simaxis.parse_spec(a.small)
    cmd = [SENSOR, "--tcp", "127.0.0.1:0", "--source", f"sim:{a.small}",
           "--rate", f"{SMALL_RATE:g}"]
    print(f"== Tracking on a small dirty view: {p['n']} px at {p['ppb']:g} px per bit "
          f"({p['n'] / p['ppb']:.0f} bits), dirt on {p['dirt'] * 100:g} % of the tape, "
          f"{SMALL_RATE:g} frames/s")
    ready, text = start_sensor(cmd, tmp, "sensor-small.log", procs, r"127\.0\.0\.1:(\d+)\b")
    if ready is None:
        print("demo: the second plim-sensor did not start:\n" + text)
        return False
    port = int(ready.group(1))
    print(f"   {'tracking':>8} {'frames':>7} {'valid':>7} {'availability':>12} "
          f"{'tracked':>8} {'jumps':>6}")
    shares = {}
    with modbus.connect(f"tcp:127.0.0.1:{port}", timeout=2.0) as s:
        count = a.frames or int(round(p["period_s"] * SMALL_RATE))
        for setting in (1, 0):
            s.set("tracking", setting)
            s.read()
            first = s.read()
            jumps0 = s.get("jumps")
            f0, v0, tr, seen = first["frames"], first["valid_frames"], 0, 0
            while True:
                r = s.read()
                seen += 1
                tr += int(r["valid"] and "tracking" in r["status"])
                if r["frames"] - f0 >= count:
                    break
                time.sleep(0.01)
            frames, valid = r["frames"] - f0, r["valid_frames"] - v0
            share = 100.0 * valid / max(1, frames)
            shares.setdefault(setting, []).append(share)
            print(f"   {'on' if setting else 'off':>8} {frames:7d} {valid:7d} {share:11.1f} % "
                  f"{100.0 * tr / max(1, seen):7.0f} % {s.get('jumps') - jumps0:6d}")
    span = f"{count} frames" if a.frames else "one cycle of the axis"
    print(f"   valid frames over {span}: {shares[1][0]:.1f} % with tracking, "
          f"{shares[0][0]:.1f} % without (tracked: the polls whose reading followed the track)")
    return True

if __name__ == "__main__":
    sys.exit(main())
