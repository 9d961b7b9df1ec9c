"""A Modbus TCP peer that resets the connection (SO_LINGER 0, then close):
the request fails as a plim.modbus.ModbusError naming the link, and
``plim read`` says so on one line with exit status 1. The peer is a small
server in the test, on 127.0.0.1 only."""

from __future__ import annotations

import io
import socket
import struct
import threading

import pytest

pytest.importorskip("pymodbus")
pytest.importorskip("serial")

from plim import cli  # noqa: E402
from plim import modbus as mb  # noqa: E402


class ResetServer:
    """Accepts on 127.0.0.1 and resets each connection: at once, or after
    the first request arrived."""

    def __init__(self, after_request: bool):
        self.after_request = after_request
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.requests = 0
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            if self.after_request:
                conn.settimeout(30)
                try:
                    if conn.recv(260):
                        self.requests += 1
                except OSError:
                    pass
            conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            conn.close()                      # RST, not FIN

    def close(self):
        self.sock.close()


@pytest.fixture(params=[True, False], ids=["after-request", "at-accept"])
def server(request):
    s = ResetServer(after_request=request.param)
    yield s
    s.close()


def test_reset_is_a_modbus_error_naming_the_link(server):
    target = f"tcp:127.0.0.1:{server.port}"
    with pytest.raises(mb.ModbusError) as e:
        with mb.connect(target, timeout=5) as sensor:
            sensor.get("unit")
    assert target in str(e.value)
    if server.after_request:
        assert server.requests == 1
        assert "lost the connection" in str(e.value) and "reset" in str(e.value).lower()


def test_plim_read_one_line_exit_1(server, capsys):
    target = f"tcp:127.0.0.1:{server.port}"
    code = cli.main(["read", target, "--timeout", "5"], out=io.StringIO())
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.count("\n") == 1 and err.startswith("plim read: error: "), err
    assert target in err
