"""Run the real build/bin/plim-sensor for tests: a socat pty pair for
Modbus RTU, or TCP on loopback, and the sensor's standard error collected
line by line so that a test can wait for what the sensor says."""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import List, Optional

ROOT = Path(__file__).resolve().parents[2]
SENSOR = ROOT / "build" / "bin" / "plim-sensor"


class PtyPair:
    """Two pseudo-terminals joined by socat: the sensor opens `a`, the
    client `b`. (On this kernel a pty refuses parity E when its peer has it
    too; tests run both ends with parity N, which a pty ignores anyway.)"""

    def __init__(self, tmp: Path):
        if shutil.which("socat") is None:
            raise RuntimeError("socat is not installed (make installs it)")
        self.a = str(tmp / "ttyA")
        self.b = str(tmp / "ttyB")
        self.proc = subprocess.Popen(
            ["socat", f"pty,rawer,link={self.a}", f"pty,rawer,link={self.b}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 5
        while not (os.path.exists(self.a) and os.path.exists(self.b)):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("socat did not make the pty pair")
            time.sleep(0.01)

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class Sensor:
    """One plim-sensor process."""

    def __init__(self, args: List[str], ready: str = r"Modbus (RTU on|TCP listening on)",
                 timeout: float = 10.0, prefix: Optional[List[str]] = None):
        self.args = [*(prefix or []), str(SENSOR), *map(str, args)]
        self.proc = subprocess.Popen(self.args, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        self.lines: List[str] = []
        self._q: "queue.Queue[Optional[str]]" = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()
        self.ready_line = self.wait_for(ready, timeout)
        m = re.search(r"listening on (?:[\d.]+|\[[0-9a-f:]+\]):(\d+)", self.ready_line)
        self.port = int(m.group(1)) if m else None

    def _pump(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def wait_for(self, pattern: str, timeout: float = 10.0) -> str:
        """The first line (from the start) matching pattern; raises with
        everything the sensor said when it does not come."""
        rx = re.compile(pattern)
        for line in self.lines:
            if rx.search(line):
                return line
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            try:
                line = self._q.get(timeout=max(0.0, left))
            except queue.Empty:
                line = "" if left > 0 else None
                if line is None:
                    raise AssertionError(f"plim-sensor never said /{pattern}/; it said:\n"
                                         + "\n".join(self.lines)) from None
                continue
            if line is None:
                self.proc.wait()
                raise AssertionError(f"plim-sensor exited ({self.proc.returncode}) before "
                                     f"/{pattern}/; it said:\n" + "\n".join(self.lines))
            self.lines.append(line)
            if rx.search(line):
                return line

    def stop(self) -> int:
        """SIGTERM, then the exit status (and the rest of what it said)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait()
        time.sleep(0.05)
        while True:
            try:
                line = self._q.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                self.lines.append(line)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()


# The clients' default timeouts are how long a test waits for a reply that
# must come: wide, since a loaded machine (parallel test workers, other
# programs) can hold the sensor back, and a save waits for the disk
# (fsync). A reply ends the wait at once, so they cost nothing when all is
# well; a test that expects silence passes its own, short timeout.
RTU_TIMEOUT_S = 3.0
TCP_TIMEOUT_S = 5.0


def rtu_client(port: str, timeout: float = RTU_TIMEOUT_S, retries: int = 0, baud: int = 19200):
    from pymodbus.client import ModbusSerialClient
    c = ModbusSerialClient(port, baudrate=baud, parity="N", stopbits=1, timeout=timeout,
                           retries=retries)
    assert c.connect(), f"cannot open {port}"
    return c


def tcp_client(port: int, timeout: float = TCP_TIMEOUT_S, retries: int = 0):
    from pymodbus.client import ModbusTcpClient
    c = ModbusTcpClient("127.0.0.1", port=port, timeout=timeout, retries=retries)
    assert c.connect(), f"cannot connect to 127.0.0.1:{port}"
    return c


def s32(hi: int, lo: int) -> int:
    v = (hi << 16) | lo
    return v - (1 << 32) if v & 0x80000000 else v


def u32(hi: int, lo: int) -> int:
    return (hi << 16) | lo


def wait_frames(client, count: int = 1, timeout: float = 5.0) -> None:
    """Wait until the sensor has processed `count` frames (register frames)."""
    deadline = time.monotonic() + timeout
    while True:
        r = client.read_holding_registers(20, count=2, device_id=1)
        if not r.isError() and u32(*r.registers) >= count:
            return
        if time.monotonic() > deadline:
            raise AssertionError(f"the sensor processed no {count} frames in {timeout} s")
        time.sleep(0.01)
