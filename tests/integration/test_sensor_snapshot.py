"""The snapshot over the bus (docs/registers.md "Snapshot block"): the real
plim-sensor, the real pymodbus client over a socat pty pair (Modbus RTU)
and over TCP, and the real C detector (plim.native) on what the sensor
served.

* a snapshot is one frame: the profile, run through the detector here
  (plim_det_run_view() through libplim.so), gives exactly the edges, cells,
  grid and offset the snapshot says; the reading is the frame's on the
  simulated axis, and the frame is one measured after the request;
* the measurement goes on while the snapshot is read (the frame counter
  advances, the snapshot stays);
* a read reaching past the block gets exception 02;
* a request refused by write protection (locked, --read-only) gets
  exception 01 and changes nothing; after unlock it is served;
* a camera frame (frames:DIR): the frame stage's profile, a thumbnail of
  the frame's block means, the band where the frame was drawn.
"""

from __future__ import annotations

import json
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("pymodbus")

from plim import registers as R  # noqa: E402
from plim import simaxis  # noqa: E402
from plim import snapshot as snap  # noqa: E402
from plim.frames import read_frame  # noqa: E402
from plim.native import CELL_EXPECT, Detector, Library  # noqa: E402
from sensor_harness import (ROOT, PtyPair, Sensor, rtu_client, tcp_client, u32,  # noqa: E402
                            wait_frames)

REG = R.BY_NAME
SIM = "sim:n=4096,ppb=5,start_mm=2000,amp_mm=40,period_s=4,cnr=80"
RATE = 100.0
PLIM = ROOT / ".venv" / "bin" / "plim"
# wide margins for a loaded machine: a reply, the first frame, a snapshot taken
RTU_TIMEOUT = 3.0
WAIT = 60.0


@pytest.fixture(scope="module")
def lib():
    return Library()


@pytest.fixture(params=["rtu", "tcp"])
def link(request, tmp_path):
    """start(source, extra) -> (sensor, client) on RTU (pty pair) or TCP."""
    started = []

    def start(source=SIM, extra=(), rate=RATE):
        if request.param == "rtu":
            pair = PtyPair(tmp_path)
            sensor = Sensor(["--port", pair.a, "--parity", "N", "--source", source,
                             "--rate", rate, *extra])
            client = rtu_client(pair.b, timeout=RTU_TIMEOUT)
            sensor.target = [pair.b, "--parity", "N"]
            started.append((sensor, client, pair))
        else:
            sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", source, "--rate", rate, *extra])
            client = tcp_client(sensor.port, timeout=RTU_TIMEOUT)
            sensor.target = [f"tcp:127.0.0.1:{sensor.port}"]
            started.append((sensor, client, None))
        wait_frames(client, timeout=WAIT)
        return sensor, client

    yield start
    for sensor, client, pair in started:
        client.close()
        assert sensor.stop() == 0, sensor.lines
        if pair:
            pair.close()


def regs(client, addr, count):
    r = client.read_holding_registers(addr, count=count, device_id=1)
    assert not r.isError(), r
    return r.registers


def latched_frame(client):
    return u32(*regs(client, REG["frame"].addr, 2))


def frames_done(client):
    return u32(*regs(client, REG["frames"].addr, 2))


def measuring(client, frames):
    """Yield until the sensor has measured `frames` more frames (fails
    when it does not within 4 WAIT)."""
    start = frames_done(client)
    deadline = time.monotonic() + 4 * WAIT
    while frames_done(client) < start + frames:
        assert time.monotonic() < deadline, f"the sensor measured no {frames} frames"
        yield


def exception_of(rsp):
    assert rsp.isError(), rsp
    return rsp.exception_code


def q16(x):
    """A coordinate the snapshot gave as float back to its Q16 integer."""
    v = x * 65536.0
    assert v == int(v), x
    return int(v)


def check_against_detector(s, det):
    """The snapshot's view is the detector's on the snapshot's profile."""
    assert s["decimation"] == 1 and len(s["profile"]) == s["n"]
    v = det.run_view(s["profile"])
    assert s["view_status"] == {0: "ok"}.get(v["status_code"], s["view_status"])
    assert [q16(e) for e in s["edges"]] == [e for e, _ in v["edges"]]
    assert [(f["dropped"], f["rising"]) for f in s["edge_flags"]] == \
        [(bool(f & 1), bool(f & 2)) for _, f in v["edges"]]
    assert len(s["cells"]) == len(v["cells"])
    for c, (x0, f) in zip(s["cells"], v["cells"]):
        assert q16(c["x0"]) == x0
        assert (c["bit"], c["erased"], c["error"]) == (f & 1, bool(f & 2), bool(f & 4))
        assert c["expected"] == ((f & CELL_EXPECT) >> 3 if v["decoded"] else None)
    if v["cells"]:
        assert q16(s["cells"][-1]["x1"]) == v["cells_end"]
    assert s["window"]["offset"] == (v["k_first"] if v["decoded"] else None)
    assert s["window"]["bits"] == len(v["cells"]) and s["window"]["reverse"] == v["reverse"]
    assert s["grid"]["gfirst"] == v["gfirst"]
    assert q16(s["grid"]["g_ref"]) == v["g_ref_q16"]
    assert q16(s["grid"]["ppb"]) == v["ppb_q16"]
    assert s["evidence"] == -v["false_log2_q16"] / 65536.0
    assert (s["bits"], s["erased"], s["errors"]) == (v["bits"], v["erased"], v["errors"])
    return v


def test_a_snapshot_is_one_frame_as_the_detector_reads_it(link, lib):
    sensor, client = link()
    det = Detector(lib, degree=16)
    params = simaxis.parse_spec(SIM.split(":", 1)[1])
    seqs = set()
    for _ in range(3):
        before = latched_frame(client)
        s = snap.fetch(client, 1, timeout=WAIT)
        json.dumps(s)                         # JSON-serialisable as it is
        assert s["frame"] > before            # a frame measured after the request
        assert s["snap_seq"] not in seqs
        seqs.add(s["snap_seq"])
        assert s["n"] == 4096 and s["frame_w"] == 4096 and s["frame_h"] == 1
        assert s["thumbnail"] is None and s["band"] is None
        v = check_against_detector(s, det)
        assert v["valid"] and s["valid"] and s["status"] == "ok" and s["error_code"] == 0
        # the offset and the grid give the detector's reading of the frame
        pos_bits = s["window"]["offset"] + s["grid"]["g_ref"] - s["grid"]["gfirst"]
        assert pos_bits * 65536 == v["position_q16"]
        # the reading published for the frame is that frame's on the axis
        truth_mm = simaxis.true_position_mm(s["frame"], RATE, params)
        assert abs(s["position_mm"] - truth_mm) < 0.02, (s["position_mm"], truth_mm)
        assert abs(s["position_mm"] - pos_bits) < 0.05   # pitch 1 mm
        # cells are the tape's bits: no errors on a clean simulated view
        assert s["errors"] == 0 and not any(c["error"] for c in s["cells"])
        assert 4.9 < s["grid"]["ppb"] < 5.1 and 0.0 <= s["grid"]["phase"] < 1.0
        assert s["evidence"] > 14


def test_measurement_goes_on_while_the_snapshot_is_read(link):
    sensor, client = link()
    s0 = snap.fetch(client, 1, timeout=WAIT)
    h0 = snap.read_header(client, 1)
    latched = latched_frame(client)
    # read the whole snapshot again and again until the sensor has measured
    # five frames more: every read sees the same snapshot
    start = frames_done(client)
    deadline = time.monotonic() + 4 * WAIT
    while True:
        h = snap.read_header(client, 1)
        assert h == h0
        body = {n: snap.read_regs(client, 1, a, c) for n, a, c in snap.sections(h)}
        again = snap.decode(h, body)
        assert again["profile"] == s0["profile"] and again["cells"] == s0["cells"]
        if frames_done(client) >= start + 5:
            break
        assert time.monotonic() < deadline, "the sensor measured no 5 frames"
    assert latched_frame(client) > latched        # the map follows the new frames


def test_a_read_past_the_block_is_refused(link):
    sensor, client = link()
    h = snap.read_header(client, 1)
    end = snap.SNAP_BASE + h["block_regs"]        # the first address past the block
    assert h["block_regs"] > snap.SNAP_HEADER
    assert len(regs(client, end - 2, 2)) == 2
    ex = []
    for addr, count in ((end - 1, 2), (end, 1), (end - 100, 125), (snap.SNAP_BASE - 1, 2),
                        (R.MAP_SIZE - 1, 2), (500, 1)):
        ex.append(exception_of(client.read_holding_registers(addr, count=count, device_id=1)))
    assert ex == [2] * len(ex)
    # function 04 serves the block too
    r = client.read_input_registers(snap.SNAP_BASE, count=snap.SNAP_HEADER, device_id=1)
    assert not r.isError() and r.registers[0] == 1


def test_a_request_refused_by_write_protection_changes_nothing(link):
    sensor, client = link()
    first = snap.fetch(client, 1, timeout=WAIT)
    lock = REG["write_lock"].addr
    cmd = REG["command"].addr
    names = {n: v for v, n in REG["command"].names}
    assert not client.write_register(lock, 1, device_id=1).isError()
    assert not client.write_register(cmd, names["lock"], device_id=1).isError()
    before = regs(client, snap.SNAP_BASE, snap.SNAP_HEADER)
    with pytest.raises(snap.SnapshotError) as e:
        snap.request(client, 1)
    assert e.value.code == 1
    # nothing changes while the sensor measures five frames more
    for _ in measuring(client, 5):
        assert regs(client, snap.SNAP_BASE, snap.SNAP_HEADER) == before
    h = snap.read_header(client, 1)
    assert h["requests"] == first["requests"] and h["seq"] == first["snap_seq"]
    assert h["state"] == 2
    # unlocked, the same request is served: a new snapshot
    assert not client.write_register(cmd, names["unlock"], device_id=1).isError()
    again = snap.fetch(client, 1, timeout=WAIT)
    assert again["snap_seq"] == first["snap_seq"] + 1
    assert again["requests"] == first["requests"] + 1
    assert again["frame"] > first["frame"]


def test_read_only_refuses_the_request(link):
    sensor, client = link(extra=["--read-only"])
    rsp = client.write_register(REG["command"].addr, snap.COMMAND_SNAPSHOT, device_id=1)
    assert exception_of(rsp) == 1
    for _ in measuring(client, 3):
        h = snap.read_header(client, 1)
        assert (h["state"], h["seq"], h["requests"]) == (0, 0, 0)
    with pytest.raises(snap.SnapshotError):
        snap.fetch(client, 1, ask=False)


def test_a_camera_frame_gives_its_profile_thumbnail_and_band(link, lib, tmp_path):
    out = tmp_path / "frames"
    subprocess.run([PLIM, "render", "--frames", "-o", out, "--count", "3", "--seed", "11",
                    "--nominal", "--width", "1024", "--height", "120", "--lateral-px", "12",
                    "--angle-deg", "1.5"], check=True, capture_output=True)
    truth = [json.loads(line) for line in (out / "truth.jsonl").read_text().splitlines()]
    files = sorted(out.glob("*.pgm"))
    sensor, client = link(f"frames:{out}", rate=20)
    det = Detector(lib, degree=16)
    s = snap.fetch(client, 1, timeout=WAIT)
    k = s["frame"] % len(files)
    frame, _ = read_frame(files[k])
    h, w = frame.shape
    assert (s["frame_w"], s["frame_h"], s["n"]) == (w, h, w)
    # the profile is the frame stage's of that frame, the view the detector's
    prof, info = det.frame_profile(frame)
    assert s["profile"] == prof
    check_against_detector(s, det)
    assert s["valid"]
    assert abs(s["position_mm"] - truth[k]["position_mm"]) < 0.05
    # the thumbnail: block means of the frame, step 8 for 1024 x 120
    t = s["thumbnail"]
    assert t["step"] == 8 and (t["w"], t["h"]) == (w // 8, h // 8)
    full = 255 if frame.dtype == np.uint8 else max(1, int(frame.max()))
    blocks = frame[:t["h"] * 8, :t["w"] * 8].astype(np.int64)
    sums = blocks.reshape(t["h"], 8, t["w"], 8).sum(axis=(1, 3))
    want = (sums * 255 + 64 * full // 2) // (64 * full)
    assert t["pixels"] == want.ravel().tolist()
    # the band: the frame stage's centre line, where the frame was drawn
    b = s["band"]
    assert b["rows"] == info.rows and b["tan"] * 65536 == info.tan_q16
    assert b["y_px"] * 65536 == h * 32768 + info.lateral_q16
    assert abs(b["y_px"] - (h / 2 + truth[k]["lateral_px"])) < 1.0
    assert abs(b["angle_deg"] - truth[k]["angle_deg"]) < 0.2
    assert abs(b["thumb_y"] - b["y_px"] / 8) < 1e-9


def test_plim_snapshot_writes_the_json(link, tmp_path):
    sensor, client = link()
    client.close()                           # the command opens the link itself
    out = tmp_path / "snap.json"
    r = subprocess.run([PLIM, "snapshot", *sensor.target, "--out", out, "--timeout", "3",
                        "--wait", str(WAIT)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    for key in ("frame", "t_us", "status", "error_code", "valid", "position_mm", "n",
                "decimation", "profile", "edges", "cells", "grid", "window", "evidence",
                "thumbnail", "band"):
        assert key in s, key
    assert len(s["profile"]) == 4096 and s["cells"] and {"x0", "x1", "bit", "erased", "error"} <= \
        set(s["cells"][0])
    assert "snapshot 1" in r.stderr
    # again: the file exists
    r = subprocess.run([PLIM, "snapshot", *sensor.target, "--out", out], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "exists" in r.stderr
    # refused while locked: exit status 1, the exception named
    c = (tcp_client(sensor.port, timeout=RTU_TIMEOUT) if sensor.port
         else rtu_client(sensor.target[0], timeout=RTU_TIMEOUT))
    names = {n: v for v, n in REG["command"].names}
    assert not c.write_register(REG["write_lock"].addr, 1, device_id=1).isError()
    assert not c.write_register(REG["command"].addr, names["lock"], device_id=1).isError()
    c.close()
    r = subprocess.run([PLIM, "snapshot", *sensor.target, "--timeout", "3"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "exception 01" in r.stderr, r.stderr
