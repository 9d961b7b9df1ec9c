"""The real plim-sensor's Modbus TCP server under careless and hostile
clients on loopback: each client is served on its own, so that one that
never reads, drips a byte at a time, floods, idles or resets cannot stall a
polite client polling every 20 ms; what the server closes is logged and
counted (register clients_dropped). Also exact MBAP lengths, names and
IPv6 for --tcp."""

from __future__ import annotations

import re
import socket
import struct
import threading
import time

import pytest

from plim import registers as R
from sensor_harness import Sensor, u32

READ_BLOCK = struct.pack(">HHHBBHH", 1, 0, 6, 1, 3, 0, 46)  # 03, registers 0..45


def request(tid: int, pdu: bytes, unit: int = 1) -> bytes:
    return struct.pack(">HHHB", tid & 0xFFFF, 0, len(pdu) + 1, unit) + pdu


def recv_exactly(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError(f"closed after {len(data)} of {n} bytes")
        data += chunk
    return data


def recv_reply(sock: socket.socket) -> bytes:
    head = recv_exactly(sock, 7)
    return head + recv_exactly(sock, struct.unpack(">H", head[4:6])[0] - 1)


class Polite:
    """A client polling registers 0..45 every 20 ms in a thread; the round
    trip of each poll (s), and the polls that got no reply within 1 s."""

    def __init__(self, port: int):
        self.port = port
        self.rtt: list = []
        self.lost = 0
        self.errors: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        sock = socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        tid = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            tid += 1
            t0 = time.monotonic()
            try:
                sock.sendall(request(tid, struct.pack(">BHH", 3, 0, 46)))
                rep = recv_reply(sock)
                assert struct.unpack(">H", rep[:2])[0] == tid & 0xFFFF and rep[7] == 3
                self.rtt.append(time.monotonic() - t0)
            except (OSError, ConnectionError, AssertionError) as e:
                self.lost += 1
                self.errors.append(repr(e))
                sock.close()
                sock = socket.create_connection(("127.0.0.1", self.port), timeout=1.0)
            next_t += 0.02
            self._stop.wait(max(0.0, next_t - time.monotonic()))
        sock.close()

    def stop(self):
        self._stop.set()
        self._thread.join(5)


def block(port: int) -> list:
    with socket.create_connection(("127.0.0.1", port), timeout=2) as s:
        s.sendall(READ_BLOCK)
        rep = recv_reply(s)
    return list(struct.unpack(">46H", rep[9:9 + 92]))


def dropped(port: int) -> int:
    w = block(port)
    a = R.BY_NAME["clients_dropped"].addr
    return u32(w[a], w[a + 1])


@pytest.fixture
def sensor():
    s = Sensor(["--tcp", "127.0.0.1:0", "--source", "sim", "--tcp-timeout-ms", "1000"])
    yield s
    s.stop()


def run_polite_while(port: int, seconds: float, hostile) -> Polite:
    polite = Polite(port)
    try:
        hostile()
        time.sleep(seconds)
    finally:
        polite.stop()
    return polite


def check_polite(p: Polite, seconds: float) -> None:
    assert p.lost == 0, p.errors[:5]
    assert len(p.rtt) >= seconds / 0.02 * 0.5  # it kept polling
    assert max(p.rtt) < 0.5, max(p.rtt)


def test_a_client_that_never_reads_stalls_nobody_and_is_closed(sensor):
    stop = threading.Event()
    hog = socket.socket()
    hog.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    hog.connect(("127.0.0.1", sensor.port))
    hog.setblocking(False)

    def flood_without_reading():
        burst = READ_BLOCK * 200
        while not stop.is_set():
            try:
                hog.send(burst)
            except BlockingIOError:
                time.sleep(0.005)
            except OSError:
                return  # the sensor closed it

    t = threading.Thread(target=flood_without_reading, daemon=True)
    try:
        p = run_polite_while(sensor.port, 3.0, t.start)
    finally:
        stop.set()
        t.join(5)
        hog.close()
    check_polite(p, 3.0)
    sensor.wait_for(r"TCP: closed 127\.0\.0\.1:\d+: replies not read within the timeout", 5)
    assert dropped(sensor.port) >= 1


def test_a_client_dripping_a_byte_every_0_4_s_is_closed_after_the_timeout(sensor):
    drip = socket.create_connection(("127.0.0.1", sensor.port))
    closed = threading.Event()

    def dripping():
        for b in READ_BLOCK:
            try:
                drip.send(bytes([b]))
            except OSError:
                break
            time.sleep(0.4)
        closed.set()

    p = run_polite_while(sensor.port, 2.5, threading.Thread(target=dripping, daemon=True).start)
    check_polite(p, 2.5)
    sensor.wait_for(r"TCP: closed 127\.0\.0\.1:\d+: a request not complete within the timeout", 5)
    drip.settimeout(5)
    assert drip.recv(100) == b""  # closed by the sensor, no reply
    drip.close()


def test_a_full_table_of_idle_clients_gives_way_to_a_new_one(sensor):
    idle = [socket.create_connection(("127.0.0.1", sensor.port)) for _ in range(16)]
    try:
        time.sleep(0.1)
        w = block(sensor.port)  # the 17th client is served
        assert w[R.BY_NAME["map_version"].addr] == R.MAP_VERSION
        sensor.wait_for(r"TCP: closed 127\.0\.0\.1:\d+: the table of 16 clients is full; "
                        r"idle longest", 5)
        p = run_polite_while(sensor.port, 1.0, lambda: None)
        check_polite(p, 1.0)
    finally:
        for s in idle:
            s.close()


def test_flooding_and_reset_storms_do_not_stall_a_polite_client(sensor):
    stop = threading.Event()

    def flood():  # requests as fast as the sensor answers them
        with socket.create_connection(("127.0.0.1", sensor.port)) as s:
            tid = 0
            while not stop.is_set():
                tid += 1
                s.sendall(request(tid, struct.pack(">BHH", 3, 0, 46)) * 8)
                for _ in range(8):
                    recv_reply(s)

    def storm():  # connect, send half a request, reset
        while not stop.is_set():
            try:
                s = socket.create_connection(("127.0.0.1", sensor.port), timeout=1)
                s.send(READ_BLOCK[:5])
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                s.close()
            except OSError:
                pass

    threads = [threading.Thread(target=f, daemon=True) for f in (flood, flood, storm, storm)]
    try:
        p = run_polite_while(sensor.port, 3.0, lambda: [t.start() for t in threads])
    finally:
        stop.set()
        for t in threads:
            t.join(5)
    check_polite(p, 3.0)


def test_idle_timeout_closes_a_silent_client():
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", "sim", "--tcp-idle-s", "1"])
    try:
        s = socket.create_connection(("127.0.0.1", sensor.port))
        s.settimeout(10)
        t0 = time.monotonic()
        assert s.recv(10) == b""
        assert 0.9 < time.monotonic() - t0 < 5
        sensor.wait_for(r"TCP: closed 127\.0\.0\.1:\d+: idle longer than the idle timeout", 5)
        s.close()
    finally:
        sensor.stop()


def test_an_mbap_length_that_disagrees_with_the_pdu_changes_nothing(sensor):
    hold = R.BY_NAME["hold_ms"].addr
    pdu = struct.pack(">BHH", 6, hold, 321)  # write hold_ms = 321, 5 bytes
    for claimed in (len(pdu), len(pdu) - 1, 3):  # MBAP length (unit + PDU) too short
        with socket.create_connection(("127.0.0.1", sensor.port), timeout=2) as s:
            s.sendall(struct.pack(">HHHB", 7, 0, claimed, 1) + pdu)  # the whole PDU follows
            rep = recv_reply(s)
            assert rep[:2] == b"\x00\x07" and rep[7] == 0x86 and rep[8] == 3, rep.hex()
    with socket.create_connection(("127.0.0.1", sensor.port), timeout=2) as s:
        s.sendall(request(8, struct.pack(">BHH", 3, hold, 1)))
        assert recv_reply(s)[9:11] == b"\x00\x00"  # hold_ms not written
    # a length too long for any PDU, or a protocol other than Modbus: closed, counted
    before = dropped(sensor.port)
    for bad in (struct.pack(">HHHB", 9, 0, 300, 1) + b"\x03",
                struct.pack(">HHHBB", 9, 5, 2, 1, 3)):
        with socket.create_connection(("127.0.0.1", sensor.port), timeout=5) as s:
            s.sendall(bad)
            assert s.recv(10) == b""
    assert dropped(sensor.port) == before + 2


@pytest.mark.parametrize("spec,family,host", [("localhost:0", None, "localhost"),
                                              ("[::1]:0", socket.AF_INET6, "::1")])
def test_tcp_by_name_and_ipv6_listens_where_it_says(spec, family, host):
    try:
        socket.getaddrinfo(host, 0, family or 0)
    except socket.gaierror:
        pytest.skip(f"{host} does not resolve here")
    sensor = Sensor(["--tcp", spec, "--source", "sim"])
    try:
        m = re.search(r"listening on (\S+):(\d+) ", sensor.ready_line)
        assert m, sensor.ready_line
        addr, port = m.group(1).strip("[]"), int(m.group(2))
        assert addr != "255.255.255.255" and port > 0
        with socket.create_connection((addr, port), timeout=2) as s:
            s.sendall(READ_BLOCK)
            assert recv_reply(s)[7] == 3
    finally:
        sensor.stop()
