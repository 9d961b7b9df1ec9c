"""plim scan against the real plim-sensor on socat pty pairs: it finds a
sensor at any address (5, 200) with the default timeout and address range,
prints each sensor once with the settings it runs with, shows a progress bar
on a terminal, and says how long the scan took."""

from __future__ import annotations

import os
import re
import subprocess
import threading

import pytest

pytest.importorskip("serial")

from plim.registers import MAP_VERSION  # noqa: E402

from sensor_harness import ROOT, PtyPair, Sensor  # noqa: E402

PLIM = ROOT / ".venv" / "bin" / "plim"


def scan(*args: str, stderr=subprocess.PIPE) -> subprocess.CompletedProcess:
    return subprocess.run([str(PLIM), "scan", *args], stdout=subprocess.PIPE, stderr=stderr,
                          text=True, timeout=300)


def test_scan_finds_sensors_at_addresses_5_and_200_with_the_default_options(tmp_path):
    rigs = []
    try:
        for slave in (5, 200):
            d = tmp_path / str(slave)
            d.mkdir()
            pair = PtyPair(d)
            rigs.append((slave, pair, Sensor(["--port", pair.a, "--parity", "N", "--slave",
                                              str(slave), "--source", "sim"])))
        results = {}

        def run(slave, pair):  # both lines at once: two scans of 1..247
            results[slave] = scan(pair.b, "--baud", "19200")

        threads = [threading.Thread(target=run, args=(s, p)) for s, p, _ in rigs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for slave, pair, _ in rigs:
            r = results[slave]
            assert r.returncode == 0, (slave, r.stdout, r.stderr)
            assert r.stdout == (f"slave={slave} baud=19200 parity=N stop=1 "
                                f"map_version={MAP_VERSION}\n"), r.stderr
            m = re.search(r"1 sensor\(s\) found on \S+ \(247 addresses at 1 line setting\(s\), "
                          r"([\d.]+) s\)", r.stderr)
            assert m, r.stderr
            assert "Traceback" not in r.stderr
    finally:
        for _, pair, sensor in rigs:
            sensor.stop()
            pair.close()


def test_scan_prints_each_sensor_once_and_a_progress_bar_on_a_terminal(tmp_path):
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "3", "--source", "sim"])
    master, slave = os.openpty()
    try:
        # a pseudo-terminal takes any baud rate: the sensor answers at both,
        # and is listed once, with the settings it says it runs with
        r = scan(pair.b, "--baud", "9600,19200", "--parity", "N", "--slaves", "1-8",
                 stderr=slave)
        os.close(slave)
        slave = -1
        err = b""
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            err += chunk
        text = err.decode(errors="replace")
        assert r.returncode == 0, text
        assert r.stdout == f"slave=3 baud=19200 parity=N stop=1 map_version={MAP_VERSION}\n"
        assert re.search(r"\r  \[#+\.*\] +\d+%  9600 8N1 slave \d", text), text
        assert "100%" in text and "found 1" in text
        assert "1 sensor(s) found" in text and "(8 addresses at 2 line setting(s)" in text
    finally:
        if slave >= 0:
            os.close(slave)
        os.close(master)
        sensor.stop()
        pair.close()


def test_scan_of_an_empty_line_says_so_and_exits_1(tmp_path):
    pair = PtyPair(tmp_path)
    try:
        r = scan(pair.b, "--baud", "19200", "--parity", "N", "--slaves", "1-3")
        assert r.returncode == 1 and r.stdout == ""
        assert "no sensor found on" in r.stderr and "(3 addresses at 1 line setting(s)" in r.stderr
    finally:
        pair.close()
