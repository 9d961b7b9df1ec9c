"""Tracking through the real plim-sensor over Modbus RTU (firmware/device/measure.c):
a kidnap, a stretch printed for another position, a blank gap against
max_age_ms, tracking switched off, and the tracking registers' range checks.

Each trajectory is a profile file with t=MICROSECONDS lines (docs/tools.md).
The sensor paces it by its t= and takes each frame's time from it, and
processes every line in order (one measurement thread, no frame skipped), so
its readings are those of build/bin/plim-detect --track on the same file,
the same C path: a client polling the measurement block over RTU must find,
in every reply, the values plim-detect gives for the frame the reply latches
(register frame), the counters frames, valid_frames and jumps as counted up
to it, and status bit jump exactly while a jump lies less than 1 s back
(register age gives the reply's time). The jumps themselves are checked
against the scenario: a valid reading jumps when it is not what the track it
replaces read (the sensor kidnapped, a foreign stretch entered or left) and
that track is at most max_age old, and never otherwise.

A frame's time in the sensor is the time of its t= line from when the first
line was served, whenever the frame is processed, so a loaded machine
delays replies but changes no reading; only the visibility of bit jump (held
1 s from the jump's exposure) depends on the sensor keeping up, and the
trajectories need a few per cent of one core."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pymodbus")
from pymodbus.exceptions import ModbusException  # noqa: E402

from plim import registers as R  # noqa: E402
from plim import trajectory as tj  # noqa: E402
from plim.render import Scene, render_profile, tape_coordinate  # noqa: E402
from sensor_harness import ROOT, PtyPair, Sensor, rtu_client, s32, u32  # noqa: E402

REG = R.BY_NAME
PLIM = ROOT / ".venv" / "bin" / "plim"
DETECT = ROOT / "build" / "bin" / "plim-detect"
PERIOD = (1 << 16) - 1      # the default tape, family 16 ID 0
PITCH_UM = 1000             # and its default pitch
FRAME_US = 10_000           # the hand-made trajectories: 100 frames per second
JUMP_HOLD_NS = 1_000_000_000  # status bit jump: held 1 s after the reading that jumped
MAX_SPEED_MM_S = 10_000     # the tracking window's speed limit (not a register)
BLOCK = 40                  # registers 0..39: the measurement block up to jumps
ERROR_CODE = {name: v for v, name in REG["error_code"].names}
ERROR_CODE["too_few_bits"] = ERROR_CODE["few_bits"]  # plim-detect's name for it

pytestmark = pytest.mark.skipif(not DETECT.is_file(), reason="run make first")


# ---------------------------------------------------------------- trajectories

def write_trajectory(path: Path, frames) -> None:
    """frames: (t_us, profile) in order, as t= lines."""
    with open(path, "w") as f:
        f.write("# a trajectory for tests/integration/test_sensor_tracking.py\n")
        for t_us, prof in frames:
            f.write(f"t={t_us} " + " ".join(map(str, prof.tolist())) + "\n")


def view_bits(sc: Scene):
    ends = tape_coordinate(sc, np.array([0.0, float(sc.n)]))
    return float(ends.min()) - 8.0, float(ends.max()) + 8.0


def frame_profile(k: int, pos_bits, *, foreign=(), dirt=(), lift=0.4, seed=1, **scene):
    """Frame k's profile: the tape at pos_bits (tape coordinate, bits), or
    a lifted sensor's plain view when pos_bits is None. foreign: (lo, hi,
    shift) stretches and dirt (centre, width, value) blobs, in tape
    coordinates (fixed on the tape)."""
    sc = Scene(position_bits=20000.0 if pos_bits is None else pos_bits, **scene)
    p = sc.position_bits
    lo, hi = view_bits(sc)
    if pos_bits is None:
        sc = dataclasses.replace(sc, blank=((lo - p, hi - p, lift),))
    else:
        sc = dataclasses.replace(
            sc, foreign=tuple((a - p, b - p, s) for a, b, s in foreign if b > lo and a < hi),
            dirt=tuple((c - p, w, v) for c, w, v in dirt if lo - w < c < hi + w))
    return render_profile(sc, np.random.default_rng([seed, k]))


def plim_detect(path: Path, *args) -> list:
    out = subprocess.run([str(DETECT), *map(str, args), str(path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return [json.loads(line) for line in out.stdout.splitlines()]


def jumps_due(det, readable, max_age_ms: int, pitch_um: int = PITCH_UM) -> list:
    """The frames where the rule says a valid reading jumps.

    readable[i]: {label: tape coordinate (bits)} of what frame i may read
    (the tape under the sensor, a foreign stretch's code); every valid
    reading must be one of them (within tj.WRONG_BITS). A reading jumps when
    its label is not the one of the last valid reading and that one is at
    most max_age_ms old (else the track was dropped: a fresh start). The
    scenarios put every such change far beyond the window the motion allows
    (the speed limit over max_age), where the rule decides."""
    far = MAX_SPEED_MM_S * max_age_ms / pitch_um  # bits
    due, last = [], None
    for i, (r, cands) in enumerate(zip(det, readable)):
        if not r["valid"]:
            continue
        b = r["position_um"] / pitch_um
        label = next((k for k, c in cands.items() if abs(tj.wrap(b - c, PERIOD)) <= tj.WRONG_BITS),
                     None)
        assert label is not None, f"frame {i}: plim-detect read {b} bits, not one of {cands}"
        if last is not None and label != last[0] and r["t_us"] - last[1] <= max_age_ms * 1000:
            assert abs(tj.wrap(b - last[2], PERIOD)) > far + 50, (
                f"frame {i}: the scenario's change of {b - last[2]:.0f} bits is within the "
                "window the motion allows")
            due.append(i)
        last = (label, r["t_us"], b)
    return due


# ---------------------------------------------------------------- the sensor

class Feed:
    """A FIFO as the sensor's profile source: nothing reaches the sensor
    before start(), so that a client can configure it before its first frame."""

    def __init__(self, path: Path, data: bytes):
        self.path = path
        os.mkfifo(path)
        self._go = threading.Event()
        self._abort = False
        self._opened = False
        self._thread = threading.Thread(target=self._run, args=(data,), daemon=True)
        self._thread.start()

    def _run(self, data: bytes) -> None:
        try:
            with open(self.path, "wb") as w:  # returns when the sensor opens it
                self._opened = True
                if self._go.wait(60) and not self._abort:
                    w.write(data)
        except OSError:  # the sensor went away
            pass

    def start(self) -> None:
        self._go.set()

    def close(self) -> None:
        """After the sensor stopped: the writer ends (a broken pipe, or not
        started: released from its open by a reader of our own)."""
        self._abort = True
        self._go.set()
        fd = None if self._opened else os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)
        self._thread.join(10)
        if fd is not None:
            os.close(fd)


class Served:
    """plim-sensor on a pty pair serving profiles:PATH, and an RTU client."""

    def __init__(self, tmp: Path, source: Path):
        tmp.mkdir(parents=True, exist_ok=True)
        self.pair = PtyPair(tmp)
        try:
            self.sensor = Sensor(["--port", self.pair.a, "--parity", "N",
                                  "--source", f"profiles:{source}"])
        except BaseException:
            self.pair.close()
            raise
        try:
            self.client = rtu_client(self.pair.b, timeout=1.0, retries=2)
        except BaseException:
            self.sensor.stop()
            self.pair.close()
            raise

    def snapshot(self):
        """The measurement block (one request: one frame's values), decoded;
        None when the request failed (the harness's pty under load)."""
        try:
            r = self.client.read_holding_registers(0, count=BLOCK, device_id=1)
        except ModbusException:
            return None
        if r.isError():
            return None
        w = r.registers
        return dict(position=s32(w[0], w[1]), status=w[2], bits=w[4], errors=w[5],
                    frame=u32(*w[11:13]),
                    timestamp=(w[13] << 48) | (w[14] << 32) | (w[15] << 16) | w[16],
                    error_code=w[17], age=w[19], frames=u32(*w[20:22]),
                    valid_frames=u32(*w[22:24]), tape_um=s32(*w[30:32]), sigma=w[37],
                    jumps=u32(*w[38:40]))

    def write(self, name: str, value: int):
        return self.client.write_register(REG[name].addr, value, device_id=1)

    def close(self) -> int:
        self.client.close()
        rc = self.sensor.stop()
        self.pair.close()
        return rc


def half_away(a: int, b: int) -> int:
    """a / b rounded half away from zero (b > 0), as the firmware rounds."""
    return (a + b // 2) // b if a >= 0 else -((-a + b // 2) // b)


class Expect:
    """What every reply must hold, from plim-detect's readings of the file."""

    def __init__(self, det):
        self.det = det
        self.valid = np.cumsum([r["valid"] for r in det]).tolist()
        self.jumps = np.cumsum([r["jump"] for r in det]).tolist()
        self.jump_frames = [i for i, r in enumerate(det) if r["jump"]]
        self.offset = None  # the sensor's clock minus the file's t=
        self.jump_seen = self.jump_clear_seen = self.tracking_seen = 0
        self.bit = None  # bit jump in the last reply: "set", "clear" or None (too close to call)

    def check(self, s) -> None:
        f = s["frame"]
        assert 0 <= f < len(self.det), s
        r = self.det[f]
        what = (f, r, s)
        assert s["frames"] == f + 1, what  # every frame processed, in order
        assert s["valid_frames"] == self.valid[f], what
        assert s["jumps"] == self.jumps[f], what
        st = s["status"]
        assert bool(st & R.STATUS_VALID) == r["valid"], what
        assert bool(st & R.STATUS_TRACKING) == (r["valid"] and r["tracking"]), what
        self.tracking_seen += bool(st & R.STATUS_TRACKING)
        assert bool(st & R.STATUS_REVERSE) == (r["direction"] == "reverse"), what
        assert bool(st & R.STATUS_SOURCE_ENDED) <= (f == len(self.det) - 1), what
        assert s["error_code"] == ERROR_CODE[r["status"]], what
        assert (s["bits"], s["errors"]) == (r["bits"], r["errors"]), what
        if r["valid"]:
            um = half_away(round(r["position_um"] * 1000), 1000)
            assert s["position"] == um and s["tape_um"] == um, what
            assert s["sigma"] == min(65535, half_away(round(r["sigma_um"] * 1000), 100)), what
        else:
            assert s["position"] == -(1 << 31) and s["sigma"] == 0, what
        # the frame's time is its t=, from a fixed start
        off = s["timestamp"] - r["t_us"]
        if self.offset is None:
            self.offset = off
        assert off == self.offset, ("the sensor's frame times are not the file's", what)
        # bit jump: set while the last jump lies at most 1 s back; the reply
        # was sent age ms (floored) after the latched frame's exposure
        past = [j for j in self.jump_frames if j <= f]
        bit = bool(st & R.STATUS_JUMP)
        self.bit = None
        if past:
            since = (r["t_us"] - self.det[past[-1]]["t_us"]) * 1000 + s["age"] * 1_000_000
            if since + 3_000_000 <= JUMP_HOLD_NS:
                assert bit, ("bit jump not set", since, what)
                self.jump_seen += 1
                self.bit = "set"
            elif since - 2_000_000 > JUMP_HOLD_NS:
                assert not bit, ("bit jump still set", since, what)
                self.jump_clear_seen += 1
                self.bit = "clear"
        else:
            assert not bit, what
            self.bit = "clear"


POLL_S = 0.01  # a master polling at up to 100 Hz


def follow(served: Served, det, timeout_s: float) -> Expect:
    """Poll the measurement block until the source has ended and bit jump
    has run out, checking every reply; returns the checker, the last reply
    in .last."""
    exp = Expect(det)
    deadline = time.monotonic() + timeout_s
    failed = replies = 0
    while True:
        assert time.monotonic() < deadline, (
            f"the trajectory was not served within {timeout_s} s ({replies} replies, "
            f"{failed} failed):\n" + "\n".join(served.sensor.lines))
        s = served.snapshot()
        if s is None:
            failed += 1
        else:
            replies += 1
            if s["frames"]:
                exp.check(s)
                exp.last = s
                if s["status"] & R.STATUS_SOURCE_ENDED and exp.bit == "clear":
                    break
        time.sleep(POLL_S)
    assert failed <= max(3, replies // 10), (failed, replies)
    served.sensor.wait_for(r"source profiles ended", 5)
    return exp


def check_end(exp: Expect, det) -> dict:
    """The last reply: every line processed, the last reading valid and
    tracked (re-acquired), the jumps all counted."""
    s = exp.last
    assert s["frame"] == len(det) - 1 and s["frames"] == len(det)
    assert s["status"] & R.STATUS_SOURCE_ENDED
    assert s["status"] & R.STATUS_VALID and s["status"] & R.STATUS_TRACKING, hex(s["status"])
    assert s["jumps"] == sum(r["jump"] for r in det)
    assert s["valid_frames"] == sum(r["valid"] for r in det)
    assert s["position"] == half_away(round(det[-1]["position_um"] * 1000), 1000)
    return s


# ---------------------------------------------------------------- the tests

def test_a_kidnap_is_a_jump_seen_over_rtu_then_the_track_is_reacquired(tmp_path):
    """plim render --trajectory kidnap: the sensor lifted for a few frames and
    set down far away, twice."""
    f = tmp_path / "kidnap.txt"
    subprocess.run([PLIM, "render", "--trajectory", "kidnap", "--seed", "2", "--count", "300",
                    "-o", f], check=True, capture_output=True, timeout=120)
    truth = [json.loads(s) for s in (tmp_path / "kidnap.truth.jsonl").read_text().splitlines()]
    scene = truth[0]["scene"]
    assert (scene["degree"], scene["poly"], scene["pitch_mm"]) == (16, 0x1002D, 1.0), (
        "the sensor serves its default tape")
    det = plim_detect(f, "--track")
    assert len(det) == len(truth) == 300
    kidnaps = [t["frame"] for t in truth if t["labels"]["kidnap"]]
    assert kidnaps, "the scenario has a kidnap"
    # one label per stretch of motion: the kidnaps before the frame
    readable = [{sum(k <= t["frame"] for k in kidnaps): c for c in t["acceptable_bits"]}
                for t in truth]
    due = jumps_due(det, readable, REG["max_age_ms"].default)
    assert len(due) == len(kidnaps)
    assert [i for i, r in enumerate(det) if r["jump"]] == due

    served = Served(tmp_path / "rtu", f)
    try:
        exp = follow(served, det, timeout_s=(det[-1]["t_us"] - det[0]["t_us"]) / 1e6 + 10)
        assert exp.jump_seen, "no reply showed bit jump within 1 s of a jump"
        assert exp.jump_clear_seen, "no reply showed bit jump run out"
        s = check_end(exp, det)
        assert s["jumps"] == len(kidnaps)
        err_um = s["position"] - truth[-1]["acceptable_um"][0]
        assert abs(err_um) < 50, err_um  # and plim-detect is right
    finally:
        assert served.close() == 0


def test_a_foreign_stretch_entered_and_left_is_two_jumps(tmp_path):
    """The axis at 0.8 m/s over 500 bits of tape printed with the code of a
    position 11111 bits on: the track follows the tape up to the stretch,
    the foreign code read there is a jump, and the tape's own code after it
    is another; the last readings are tracked again."""
    p0, step, shift = 20000.3, 8.0, 11111.0
    a = p0 + 250.0
    stretch = [(a, a + 500.0, shift)]
    pos = [p0 + step * k for k in range(140)]
    f = tmp_path / "foreign.txt"
    write_trajectory(f, [((k + 1) * FRAME_US,
                          frame_profile(k, p, foreign=stretch, n=1024, ppb=6.0, cnr=60.0))
                         for k, p in enumerate(pos)])
    det = plim_detect(f, "--track")
    readable = [{"tape": p, **({"foreign": p + shift} if a - 100 < p < a + 600 else {})}
                for p in pos]
    due = jumps_due(det, readable, REG["max_age_ms"].default)
    assert len(due) == 2, due  # in, and out
    assert [i for i, r in enumerate(det) if r["jump"]] == due

    served = Served(tmp_path / "rtu", f)
    try:
        exp = follow(served, det, timeout_s=len(pos) * FRAME_US / 1e6 + 10)
        assert exp.jump_seen and exp.jump_clear_seen
        s = check_end(exp, det)
        assert s["jumps"] == 2
        assert abs(s["position"] - pos[-1] * PITCH_UM) < 50
    finally:
        assert served.close() == 0


def lifts(k_moves: int, gap_frames, away_bits: float):
    """Tape positions (None: lifted) of moves of k_moves frames at 1 bit a
    frame (0.1 m/s), each after the first set down away_bits on after a lift
    of gap_frames[i] frames; and each frame's label (the move)."""
    pos, label, p = [], [], 20000.3
    for m in range(len(gap_frames) + 1):
        if m:
            pos += [None] * gap_frames[m - 1]
            label += [None] * gap_frames[m - 1]
            p += away_bits
        pos += [p + k for k in range(k_moves)]
        label += [m] * k_moves
        p += k_moves
    return pos, label


def test_a_blank_gap_longer_than_max_age_drops_the_track_a_shorter_one_keeps_it(tmp_path):
    """Two lifts, each set down 5000 bits on: after 150 ms of blank frames
    (max_age_ms written to 100 before the first frame) the track is dropped
    and the reading there is a fresh cold one, no jump; after 40 ms the
    track is kept and the reading there is a jump. With the default 200 ms
    both would be jumps (plim-detect), so the register is what decides."""
    pos, label = lifts(50, [15, 4], 5000.0)
    f = tmp_path / "gap.txt"
    write_trajectory(f, [((k + 1) * FRAME_US, frame_profile(k, p, n=1024, ppb=6.0, cnr=60.0))
                         for k, p in enumerate(pos)])
    max_age = 100
    det = plim_detect(f, "--track", "--max-age-ms", max_age)
    readable = [{} if p is None else {m: p} for p, m in zip(pos, label)]
    due = jumps_due(det, readable, max_age)
    assert [i for i, r in enumerate(det) if r["jump"]] == due
    second = label.index(2)  # the first frame after the short lift
    assert due == [second], due
    first = label.index(1)   # after the long lift: read cold, no track
    assert det[first]["valid"] and not det[first]["tracking"] and not det[first]["jump"]
    assert det[first + 1]["tracking"]
    default = plim_detect(f, "--track")
    assert sum(r["jump"] for r in default) == 2  # the long lift is within 200 ms

    feed = Feed(tmp_path / "gap.fifo", f.read_bytes())
    served = Served(tmp_path / "rtu", feed.path)
    try:
        assert not served.write("max_age_ms", max_age).isError()
        assert served.client.read_holding_registers(
            REG["max_age_ms"].addr, count=1, device_id=1).registers == [max_age]
        feed.start()
        exp = follow(served, det, timeout_s=len(pos) * FRAME_US / 1e6 + 10)
        assert exp.jump_seen and exp.jump_clear_seen
        s = check_end(exp, det)
        assert s["jumps"] == 1
    finally:
        assert served.close() == 0
        feed.close()


def dirty_view(frames: int = 200):
    """A small dirty view (256 px at 5 px per bit: 51 bits in view, contrast
    30) moving at 0.7 bit a frame over dirt fixed on the tape: one blob in
    10 bits, 0.5..3 bits wide, dark or bright (plim.render.sample_dirt's)."""
    rng = np.random.default_rng(5)
    p0, step = 30000.3, 0.7
    lo, hi = p0 - 100.0, p0 + step * frames + 100.0
    blobs = [(float(rng.uniform(lo, hi)), float(rng.uniform(0.5, 3.0)),
              float(rng.uniform(0.0, 0.3)) if rng.random() < 0.5 else float(rng.uniform(0.9, 1.1)))
             for _ in range(int((hi - lo) / 10.0))]
    pos = [p0 + step * k for k in range(frames)]
    return pos, [((k + 1) * FRAME_US, frame_profile(k, p, dirt=blobs, n=256, ppb=5.0, cnr=30.0))
                 for k, p in enumerate(pos)]


def test_tracking_off_reads_every_frame_cold(tmp_path):
    """The same small dirty view served twice: tracking on (the default),
    the sensor reads what plim-detect --track reads; tracking written to 0
    before the first frame, what plim-detect reads with every frame a cold
    start: no status bit tracking, no jump, and fewer valid readings (a cold
    reading's false-reading bound counts every offset of the tape)."""
    pos, frames = dirty_view()
    f = tmp_path / "dirty.txt"
    write_trajectory(f, frames)
    tracked = plim_detect(f, "--track")
    cold = plim_detect(f)
    readable = [{"tape": p} for p in pos]
    for det in (tracked, cold):
        assert jumps_due(det, readable, REG["max_age_ms"].default) == []  # and none wrong
    assert not any(r["jump"] or r["tracking"] for r in cold)
    n_tracked, n_cold = sum(r["valid"] for r in tracked), sum(r["valid"] for r in cold)
    assert n_cold < 0.8 * n_tracked, (n_cold, n_tracked)
    assert tracked[-1]["valid"] and tracked[-1]["tracking"]

    got = {}
    for name, det, value in (("on", tracked, None), ("off", cold, 0)):
        feed = Feed(tmp_path / f"{name}.fifo", f.read_bytes())
        served = Served(tmp_path / f"rtu-{name}", feed.path)
        try:
            if value is not None:
                assert not served.write("tracking", value).isError()
            assert served.client.read_holding_registers(
                REG["tracking"].addr, count=1, device_id=1).registers == [
                    REG["tracking"].default if value is None else value]
            feed.start()
            exp = follow(served, det, timeout_s=len(pos) * FRAME_US / 1e6 + 10)
            got[name] = exp.last
            assert (exp.tracking_seen > 0) == (value is None), exp.tracking_seen
        finally:
            assert served.close() == 0
            feed.close()
    assert got["on"]["valid_frames"] == n_tracked and got["on"]["status"] & R.STATUS_TRACKING
    assert got["off"]["valid_frames"] == n_cold and got["off"]["jumps"] == 0
    assert not got["off"]["status"] & R.STATUS_TRACKING


def test_tracking_limits_out_of_range_get_exception_03_and_change_nothing(tmp_path):
    """max_accel, cold_every, max_age_ms and tracking: a value outside the
    register's range, alone (function 06) or in a write of all four
    (function 16), gets exception 03; the registers keep their values and
    nothing is flagged unsaved; the same write in range is served."""
    served = Served(tmp_path / "rtu", Path("/dev/null"))
    names = ["max_accel", "cold_every", "max_age_ms"]
    try:
        first = REG["max_accel"].addr
        assert [REG[n].addr for n in names] == [first, first + 1, first + 2]
        assert REG["tracking"].addr == first - 2  # 120 (command) between them

        def limits():
            return served.client.read_holding_registers(first - 2, count=5,
                                                        device_id=1).registers

        def unsaved():
            r = served.client.read_holding_registers(REG["status"].addr, count=1, device_id=1)
            assert not r.isError(), r
            return r.registers[0] & R.STATUS_UNSAVED

        before = limits()
        assert before == [REG["tracking"].default, 0] + [REG[n].default for n in names]
        bad = {"max_accel": [REG["max_accel"].min - 1, 0],
               "cold_every": [0, REG["cold_every"].max + 1, 65535],
               "max_age_ms": [REG["max_age_ms"].min - 1, 0, REG["max_age_ms"].max + 1],
               "tracking": [2, 65535]}
        for name, values in bad.items():
            for v in values:
                rsp = served.write(name, v)
                assert rsp.isError() and rsp.exception_code == 3, (name, v, rsp)
        good = [REG[n].min for n in names]
        for i, n in enumerate(names):
            row = list(good)
            row[i] = bad[n][0]
            rsp = served.client.write_registers(first, row, device_id=1)
            assert rsp.isError() and rsp.exception_code == 3, (n, rsp)
        assert limits() == before and not unsaved()
        # in range, the same two ways
        rsp = served.client.write_registers(first, good, device_id=1)
        assert not rsp.isError(), rsp
        assert limits()[2:] == good and unsaved()
        for n in names:
            assert not served.write(n, REG[n].max).isError(), n
        assert not served.write("tracking", 0).isError()
        assert limits() == [0, 0] + [REG[n].max for n in names]
    finally:
        assert served.close() == 0
