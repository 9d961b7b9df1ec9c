#!/usr/bin/env python3
"""bench_bus.py - plim-sensor's field bus under line noise and hostile clients
(make bench; figures in docs/sensor.md and docs/reliability.md).

1. RTU under line noise: an outside master (minimalmodbus, not our code)
   polls registers 0..2 every 20 ms over a socat pty pair, with the sensor
   at 8E1 (its silent intervals those of 11-bit characters), at 19200 and
   115200 baud. Every 50 polls a noise burst goes onto the same line at a
   random moment of the poll cycle, in turn: one stray byte, ten random
   bytes, a request for another slave, a truncated request. A lost poll
   is one without a good reply within 0.3 s; it is put down to a burst
   written between 5 ms before it began and its end, else it counts as
   lost otherwise. Goal: at most one lost poll per burst, none otherwise.
2. TCP with hostile clients: a polite client polls registers 0..45 every
   20 ms over loopback while 16 hostile clients run together in another
   process (4 that never read their replies, 3 that drip one byte every
   0.4 s, 4 that connect and idle, 3 that flood requests at full speed,
   2 connect-and-reset storms), each starting again when the sensor closes
   it. Goal: p99 round trip <= 5 ms, no lost poll.

    bench_bus.py [--polls N] [--tcp-seconds S] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import random
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SENSOR = os.path.join(ROOT, "build", "bin", "plim-sensor")
sys.path.insert(0, os.path.join(ROOT, "host"))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import bench_sensor  # noqa: E402  (the one way to start a sensor and wait for it)

P99_GOAL_MS = 5.0


# ------------------------------------------------------------------ the sensor


def start_sensor(args, tmp):
    """plim-sensor started with ARGS: (process, its log, the TCP port or None)."""
    return bench_sensor.start(args, tmp)


def stop_sensor(p, log):
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=10)
    text = open(log).read()
    m = re.search(r"latency .*: median (\d+) us, p99 (\d+) us, max (\d+) us", text)
    return (dict(zip(("median_us", "p99_us", "max_us"), map(int, m.groups()))) if m else {},
            text)


def crc16(frame: bytes) -> bytes:
    """The CRC an RTU frame carries, by minimalmodbus (not our code)."""
    import minimalmodbus
    return minimalmodbus._calculate_crc(frame)


# ------------------------------------------------------------------ RTU under noise


def bursts():
    """The four kinds of noise, in turn."""
    rng = random.Random(1)
    other = bytes([2, 3, 0, 0, 0, 3])
    ours = bytes([1, 3, 0, 0, 0, 3])
    while True:
        yield "one stray byte", bytes([0x05])
        yield "ten random bytes", bytes(rng.randrange(256) for _ in range(10))
        yield "a request for slave 2", other + crc16(other)
        yield "a truncated request", (ours + crc16(ours))[:5]


def rtu_noise(baud: int, polls: int, tmp: str) -> dict:
    import minimalmodbus
    import serial

    a, b = os.path.join(tmp, f"A{baud}"), os.path.join(tmp, f"B{baud}")
    socat = subprocess.Popen(["socat", f"pty,rawer,link={a}", f"pty,rawer,link={b}"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    while not (os.path.exists(a) and os.path.exists(b)):
        time.sleep(0.01)
    # the sensor at 8E1; the master's end at N: a pty refuses E on both ends, and ignores it
    p, log, _ = start_sensor(["--port", a, "--baud", str(baud), "--parity", "E",
                              "--source", "sim:start_mm=500,amp_mm=0"], tmp)
    inst = minimalmodbus.Instrument(b, 1, close_port_after_each_call=False)
    inst.serial.baudrate = baud
    inst.serial.parity = serial.PARITY_NONE
    inst.serial.timeout = 0.3
    noise = os.open(b, os.O_WRONLY | os.O_NOCTTY)
    kinds = bursts()
    records, burst_times = [], []
    rng = random.Random(2)
    try:
        time.sleep(0.3)
        t_next = time.monotonic()
        for k in range(polls):
            if k % 50 == 25:  # a burst at a random moment of this poll cycle
                when = t_next + rng.uniform(0.0, 0.02)
                kind, data = next(kinds)

                def inject(when=when, data=data, kind=kind):
                    time.sleep(max(0.0, when - time.monotonic()))
                    os.write(noise, data)
                    burst_times.append((time.monotonic(), kind))

                threading.Thread(target=inject, daemon=True).start()
            time.sleep(max(0.0, t_next - time.monotonic()))
            t0 = time.monotonic()
            try:
                inst.read_registers(0, 3, functioncode=3)
                ok = True
            except (IOError, ValueError, minimalmodbus.ModbusException):
                ok = False
            records.append((t0, time.monotonic(), ok))
            t_next = max(t_next + 0.02, time.monotonic())
        time.sleep(0.1)
    finally:
        os.close(noise)
        inst.serial.close()
        lat, text = stop_sensor(p, log)
        socat.terminate()
        socat.wait(5)
    lost = [(t0, t1) for t0, t1, ok in records if not ok]
    per_burst = {}
    otherwise = 0
    for t0, t1 in lost:
        hit = [i for i, (tb, _) in enumerate(burst_times) if t0 - 0.005 <= tb <= t1]
        if hit:
            per_burst[hit[0]] = per_burst.get(hit[0], 0) + 1
        else:
            otherwise += 1
    by_kind = {}
    for i, (_, kind) in enumerate(burst_times):
        by_kind.setdefault(kind, [0, 0])
        by_kind[kind][0] += 1
        by_kind[kind][1] += per_burst.get(i, 0)
    return {"baud": baud, "polls": len(records), "bursts": len(burst_times), "lost": len(lost),
            "lost_at_a_burst": sum(per_burst.values()),
            "max_lost_per_burst": max(per_burst.values(), default=0),
            "lost_otherwise": otherwise,
            "by_kind": {k: {"bursts": v[0], "lost": v[1]} for k, v in by_kind.items()},
            "framing_errors_logged": None, "sensor_latency": lat}


# ------------------------------------------------------------------ TCP, hostile clients


def hostile(port: int, stop) -> None:
    """16 hostile clients in threads of this process, until stop is set."""
    read = struct.pack(">HHHBBHH", 1, 0, 6, 1, 3, 0, 46)

    def connect():
        while not stop.is_set():
            try:
                return socket.create_connection(("127.0.0.1", port), timeout=1)
            except OSError:
                time.sleep(0.05)
        return None

    def never_reads():
        while not stop.is_set():
            s = connect()
            if s is None:
                return
            s.setblocking(False)
            try:
                while not stop.is_set():
                    try:
                        s.send(read * 100)
                    except BlockingIOError:
                        time.sleep(0.01)
            except OSError:
                pass
            s.close()

    def drip():
        while not stop.is_set():
            s = connect()
            if s is None:
                return
            try:
                for byte in read * 1000:
                    if stop.is_set():
                        break
                    s.send(bytes([byte]))
                    time.sleep(0.4)
            except OSError:
                pass
            s.close()

    def idle():
        while not stop.is_set():
            s = connect()
            if s is None:
                return
            s.settimeout(0.5)
            try:
                while not stop.is_set() and s.recv(1) != b"":
                    pass
            except socket.timeout:
                while not stop.is_set():
                    try:
                        if s.recv(1) == b"":
                            break
                    except socket.timeout:
                        continue
                    except OSError:
                        break
            except OSError:
                pass
            s.close()

    def flood():
        while not stop.is_set():
            s = connect()
            if s is None:
                return
            try:
                while not stop.is_set():
                    s.sendall(read * 8)
                    got = 0
                    while got < 8 * 101:
                        chunk = s.recv(65536)
                        if not chunk:
                            raise OSError("closed")
                        got += len(chunk)
            except OSError:
                pass
            s.close()

    def storm():
        while not stop.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", port), timeout=1)
                s.send(read[:5])
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                s.close()
            except OSError:
                time.sleep(0.01)

    kinds = [never_reads] * 4 + [drip] * 3 + [idle] * 4 + [flood] * 3 + [storm] * 2
    threads = [threading.Thread(target=f, daemon=True) for f in kinds]
    for t in threads:
        t.start()
    stop.wait()


def _hostile_main(port, stop):
    ev = threading.Event()

    def watch():
        stop.wait()
        ev.set()

    threading.Thread(target=watch, daemon=True).start()
    hostile(port, ev)


def connect_polite(port: int) -> socket.socket:
    """A connection for the polite client (its SYN may wait behind a storm's)."""
    for _ in range(20):
        try:
            s = socket.create_connection(("127.0.0.1", port), timeout=1)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            return s
        except OSError:
            continue
    raise SystemExit("bench_bus: the polite client cannot connect")


def read_u32(sock: socket.socket, addr: int) -> int:
    sock.sendall(struct.pack(">HHHBBHH", 0xFFFF, 0, 6, 1, 3, addr, 2))
    data = b""
    while len(data) < 13:
        data += sock.recv(13 - len(data))
    return struct.unpack(">I", data[9:13])[0]


def tcp_hostile(seconds: float, tmp: str) -> dict:
    p, log, port = start_sensor(["--tcp", "127.0.0.1:0", "--source",
                                 "sim:start_mm=500,amp_mm=0"], tmp)
    stop = mp.Event()
    proc = mp.Process(target=_hostile_main, args=(port, stop), daemon=True)
    proc.start()
    time.sleep(2.0)  # the hostile clients in place
    sock = connect_polite(port)
    rtt, lost, tid = [], 0, 0
    t_end = time.monotonic() + seconds
    t_next = time.monotonic()
    while time.monotonic() < t_end:
        time.sleep(max(0.0, t_next - time.monotonic()))
        tid = (tid + 1) & 0xFFFF
        t0 = time.perf_counter()
        try:
            sock.sendall(struct.pack(">HHHBBHH", tid, 0, 6, 1, 3, 0, 46))
            want, data = 9 + 92, b""
            while len(data) < want:
                chunk = sock.recv(want - len(data))
                if not chunk:
                    raise OSError("closed by the sensor")
                data += chunk
            if data[:2] != struct.pack(">H", tid):
                raise OSError("wrong transaction")
            rtt.append(time.perf_counter() - t0)
        except OSError:
            lost += 1
            sock.close()
            sock = connect_polite(port)
        t_next += 0.02
    from plim.registers import BY_NAME
    dropped = read_u32(sock, BY_NAME["clients_dropped"].addr)
    sock.close()
    stop.set()
    proc.join(10)
    if proc.is_alive():
        proc.terminate()
    lat, text = stop_sensor(p, log)
    closed = [m.split(";")[0] for m in
              re.findall(r"TCP: closed \S+: (.+?) \(\d+ so far\)", text)]
    rtt_ms = sorted(x * 1000 for x in rtt)
    q = lambda f: rtt_ms[min(len(rtt_ms) - 1, int(f * len(rtt_ms)))] if rtt_ms else None
    return {"seconds": seconds, "polls": len(rtt) + lost, "lost": lost,
            "median_ms": q(0.5), "p99_ms": q(0.99), "max_ms": rtt_ms[-1] if rtt_ms else None,
            "clients_dropped": dropped,
            "closed_by_reason_logged": {r.strip(): closed.count(r) for r in set(closed)},
            "sensor_latency": lat}


# ------------------------------------------------------------------ main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--polls", type=int, default=10000, help="RTU polls per baud rate")
    ap.add_argument("--tcp-seconds", type=float, default=60.0)
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)
    out = {"rtu": [], "tcp": None}
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        for baud in (19200, 115200):
            r = rtu_noise(baud, args.polls, tmp)
            out["rtu"].append(r)
            good = r["max_lost_per_burst"] <= 1 and r["lost_otherwise"] == 0
            ok &= good
            print(f"RTU {baud} 8E1, {r['polls']} polls every 20 ms, {r['bursts']} bursts: "
                  f"lost {r['lost']} ({r['lost_at_a_burst']} at a burst, at most "
                  f"{r['max_lost_per_burst']} per burst; {r['lost_otherwise']} otherwise) "
                  f"[goal <= 1 per burst, 0 otherwise: {'met' if good else 'NOT MET'}]")
            for kind, v in r["by_kind"].items():
                print(f"    {kind:<22} {v['bursts']:4d} bursts, {v['lost']:4d} polls lost")
        r = tcp_hostile(args.tcp_seconds, tmp)
        out["tcp"] = r
        good = r["lost"] == 0 and r["p99_ms"] is not None and r["p99_ms"] <= P99_GOAL_MS
        ok &= good
        print(f"TCP, polite client every 20 ms for {r['seconds']:g} s with 16 hostile clients: "
              f"{r['polls']} polls, lost {r['lost']}, round trip median {r['median_ms']:.2f} ms, "
              f"p99 {r['p99_ms']:.2f} ms, max {r['max_ms']:.2f} ms "
              f"[goal p99 <= {P99_GOAL_MS:g} ms, 0 lost: {'met' if good else 'NOT MET'}]")
        print(f"    connections the sensor closed (register clients_dropped): "
              f"{r['clients_dropped']}; logged (the first 10 of each kind, then every 1000th):")
        for reason, n in sorted(r["closed_by_reason_logged"].items()):
            print(f"      {reason}: {n}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
