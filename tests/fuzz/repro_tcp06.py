#!/usr/bin/env python3
"""Open finding (docs/reliability.md): over Modbus TCP, a write single
register (06) whose MBAP length counts bytes after the PDU is applied, then
answered with exception 03.

    python3 tests/fuzz/repro_tcp06.py [build/bin/plim-sensor]

Starts plim-sensor on 127.0.0.1 (a free port, the simulated source), reads
hold_ms (register 114), writes hold_ms = 250 with function 06 and two bytes
after the PDU (MBAP length 8 instead of 6), reads hold_ms again. Exit status
1 while the finding is there (an exception reply, yet the register
changed), 0 once a refused write leaves the register alone or the write is
answered normally. Not part of `make test`: the fuzz target's regression
input (tests/fuzz/regressions/fuzz_modbus/tcp-06-applied-then-exception-03)
is, through `make fuzz-strict`.
"""

import os
import re
import socket
import struct
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def xfer(sock, tid, pdu, extra=b""):
    sock.sendall(struct.pack(">HHHB", tid, 0, len(pdu) + len(extra) + 1, 1) + pdu + extra)
    sock.settimeout(2.0)
    reply = b""
    while len(reply) < 7 or len(reply) < 6 + struct.unpack(">H", reply[4:6])[0]:
        chunk = sock.recv(300)
        if not chunk:
            break
        reply += chunk
    return reply


def main():
    exe = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "build/bin/plim-sensor")
    p = subprocess.Popen([exe, "--source", "sim", "--tcp", "127.0.0.1:0"],
                         stderr=subprocess.PIPE, text=True)
    try:
        port = None
        t0 = time.time()
        while port is None and time.time() - t0 < 10:
            m = re.search(r"127\.0\.0\.1:(\d+)", p.stderr.readline())
            if m:
                port = int(m.group(1))
        if port is None:
            print("plim-sensor did not say which port it listens on")
            return 2
        with socket.create_connection(("127.0.0.1", port)) as s:
            before = xfer(s, 1, bytes.fromhex("0300720001"))
            reply = xfer(s, 2, bytes.fromhex("06007200fa"), b"\0\0")
            after = xfer(s, 3, bytes.fromhex("0300720001"))
    finally:
        p.terminate()
        p.wait()
    print("read hold_ms          ->", before.hex())
    print("06 hold_ms=250 +2 B   ->", reply.hex())
    print("read hold_ms          ->", after.hex())
    refused = len(reply) == 9 and reply[7] == 0x86
    changed = before[-2:] != after[-2:]
    if refused and changed:
        print("FINDING: the write was answered with exception %02x, yet hold_ms changed" % reply[8])
        return 1
    print("ok: %s" % ("refused and unchanged" if refused else "answered normally"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
