"""An outside Modbus master, mbpoll (Debian's mbpoll, not our code), reads
the right position from the real plim-sensor, over Modbus TCP and over
Modbus RTU on a socat pty pair."""

from __future__ import annotations

import re
import shutil
import subprocess
import time

import pytest

from plim import simaxis
from sensor_harness import PtyPair, Sensor, tcp_client, wait_frames

MBPOLL = shutil.which("mbpoll")
SIM = "start_mm=777,amp_mm=0,cnr=100"  # a tape standing still at 777 mm


def mbpoll(*args) -> list:
    r = subprocess.run([MBPOLL, "-1", "-0", *map(str, args)], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    return [int(v) for v in re.findall(r"^\[\d+\]:\s+(-?\d+)", r.stdout, re.M)]


@pytest.mark.skipif(MBPOLL is None, reason="mbpoll is not installed (make installs it)")
def test_mbpoll_reads_the_position_over_tcp_and_rtu(tmp_path):
    truth_um = simaxis.true_position_mm(0, 100, simaxis.parse_spec(SIM)) * 1000
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"sim:{SIM}"])
    try:
        c = tcp_client(sensor.port)
        wait_frames(c)
        c.close()
        pos, = mbpoll("-m", "tcp", "-p", sensor.port, "-a", 1, "-r", 0, "-c", 1, "-t", "4:int",
                      "-B", "127.0.0.1")
        assert abs(pos - truth_um) < 30
        status, quality = mbpoll("-m", "tcp", "-p", sensor.port, "-a", 1, "-r", 2, "-c", 2,
                                 "-t", "3", "127.0.0.1")
        assert status & 1 and 0 < quality <= 100
    finally:
        sensor.stop()
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "3", "--source", f"sim:{SIM}"])
    try:
        sensor.wait_for("RTU on")
        time.sleep(0.2)  # the first frames (100 frames/s)
        pos, = mbpoll("-m", "rtu", "-b", 19200, "-P", "none", "-d", 8, "-s", 1, "-a", 3,
                      "-r", 0, "-c", 1, "-t", "4:int", "-B", "-o", "0.5", pair.b)
        assert abs(pos - truth_um) < 30
    finally:
        sensor.stop()
        pair.close()
