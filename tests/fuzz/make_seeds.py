#!/usr/bin/env python3
"""Write the seed corpora of the libFuzzer targets (tests/fuzz/corpus/).

    python3 tests/fuzz/make_seeds.py [--gen build/gen]

The seeds are made from files the other tests already use, in each
target's input format (the comment at the top of tests/fuzz/fuzz_*.c):

  det     rendered profiles of tests/firmware/golden/det_cases.txt
  frame   frames made of those profiles: a band of rows between two
          quiet margins, 8- and 16-bit
  modbus  every literal frame of tests/modbus_frames.txt as an RTU
          request, the same requests over TCP (MBAP header), the whole
          file as one session, a direct write and a published reading
  config  configuration files as plim-sensor saves them (the defaults of
          the register table in build/gen/plim_registers.h), one with a
          bad value, a torn one, a text to save

Checked in; rerun only when an input format changes. CRCs: the literal
frames carry theirs; the configuration file's CRC-32 is zlib's.
"""

import argparse
import os
import re
import struct
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HEADER = b"# plim-sensor configuration (name=value; the crc32 line checks the rest)\n"


def golden():
    cases, name = {}, None
    with open(os.path.join(ROOT, "tests/firmware/golden/det_cases.txt")) as f:
        for line in f:
            if line.startswith("# case "):
                name = line.split()[2]
            elif not line.startswith("#") and name and line.strip():
                cases[name] = [int(v) for v in line.split()]
                name = None
    return cases


def put(dirname, name, data):
    os.makedirs(dirname, exist_ok=True)
    with open(os.path.join(dirname, name), "wb") as f:
        f.write(data)


def det_seeds(out, cases):
    def seed(flags, sel, cfg, samples, len_check=0, npat=0):
        return (bytes([flags, sel]) + cfg + bytes([len_check, npat]) +
                struct.pack("<%dH" % len(samples), *samples))
    zero = bytes(32)
    for name in ("clean_forward", "clean_reverse", "small_view", "dim_uneven_8bit",
                 "dirt", "distractor_grating"):
        put(out, name, seed(0, 0, zero, cases[name]))
    # marker mode: family 7 (pattern degree byte 0 -> 7), ID 11
    put(out, "marker_7_id11", seed(0x20, 0, bytes([0, 11]) + bytes(30), cases["marker_7_id11"]))
    # the configuration fields mapped into range (mode 2), from the defaults' words
    cfg = struct.pack("<8I", 999, 8, 14 << 16, 9829, 4, 3, 12, 70)
    put(out, "small_view_cfg_in_range", seed(0x08, 0, cfg, cases["small_view"]))


def frame_seeds(out, cases):
    def frame(profile, bpp, rows=16, margin=4, pad=0):
        w = len(profile)
        top = max(profile)
        body = bytearray()
        for y in range(rows):
            inside = margin <= y < rows - margin
            for v in profile:
                v = v if inside else 3277
                v = v if bpp == 2 else (v * 255) // max(top, 1)
                body += struct.pack("<H", v) if bpp == 2 else bytes([v & 0xFF])
            body += bytes(pad)
        return bytes([1 if bpp == 2 else 0]) + struct.pack("<H", w) + bytes([pad]) + bytes(body)
    put(out, "small_view_8bit", frame(cases["small_view"], 1))
    put(out, "small_view_16bit_pad", frame(cases["small_view"], 2, pad=6))
    put(out, "marker_512_8bit", frame(cases["marker_7_id11"], 1, rows=12, margin=3))
    seed = bytearray(frame(cases["clean_forward"], 1, rows=12, margin=3))
    seed[0] |= 2  # then detect
    put(out, "clean_forward_8bit_detect", bytes(seed))


def modbus_frames():
    frames = []
    with open(os.path.join(ROOT, "tests/modbus_frames.txt")) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            name, req, _arrow, _rep = line.split()
            frames.append((name, bytes.fromhex(req)))
    return frames


def record(kind, payload):
    assert len(payload) < 256
    return bytes([kind, len(payload)]) + payload


def modbus_seeds(out):
    frames = modbus_frames()
    session = b""
    for i, (name, req) in enumerate(frames):
        put(out, "rtu_" + name, record(1, req))
        pdu = req[1:-2]
        mbap = struct.pack(">HHHB", 0x100 + i, 0, len(pdu) + 1, req[0])
        put(out, "tcp_" + name, record(0, mbap + pdu))
        session += record(1, req)
    put(out, "rtu_session", session)
    # a write of hold_ms = 250 without its CRC (the harness appends it), read back
    put(out, "rtu_crc_added_write_read", record(2, bytes.fromhex("0106007200fa")) +
        record(2, bytes.fromhex("010300720001")))
    # plim_sensor_write: offset (105, 2 words) = -100
    put(out, "write_offset", record(3, struct.pack("<HB", 105, 2) + struct.pack("<HH", 0xFFFF, 0xFF9C)))
    # a valid reading (tape 1234.5 um), then the preset command over TCP
    reading = bytes([1]) + struct.pack("<HHiHhhBHHHHI", 0, 0, int(1234.5 * 16), 500, 0, 0, 97,
                                       200, 1, 100, 50, 42)
    preset = struct.pack(">HHHB", 7, 0, 6, 1) + bytes.fromhex("0600785052")
    put(out, "publish_then_preset", record(4, reading) + record(0, preset))
    # the same request straight into plim_mb_handle (TCP and RTU servers)
    put(out, "direct_tcp_read", record(5, struct.pack(">HHHB", 9, 0, 6, 1) + bytes.fromhex("0300000004")))
    put(out, "direct_rtu_read", record(6, bytes.fromhex("0103000000044409")))


def registers(gen):
    text = open(os.path.join(gen, "plim_registers.h")).read()
    table = text[text.index("plim_reg_writable[] = {"):]
    regs = []
    for m in re.finditer(r'\{"(\w+)", (\d+)u, (\d+)u, (\d+)u, (\d+)u, (-?\d+),', table):
        name, _addr, _words, _signed, readable, default = m.groups()
        if readable == "1":
            regs.append((name, int(default)))
    if not regs:
        raise SystemExit("no writable registers found in %s/plim_registers.h" % gen)
    return regs


def config_file(text):
    body = HEADER + text
    return body + b"crc32=%08x\n" % (zlib.crc32(body) & 0xFFFFFFFF)


def config_seeds(out, gen):
    regs = registers(gen)
    text = b"".join(b"%s=%d\n" % (n.encode(), v) for n, v in regs)
    put(out, "saved_defaults", bytes([0, 0]) + config_file(text))
    edited = text.replace(b"hold_ms=0\n", b"hold_ms=250\n").replace(b"unit=0\n", b"unit=2\n")
    put(out, "saved_edited", bytes([0, 0]) + config_file(edited))
    # the text alone: the harness adds header (bit 1) and CRC (bit 0)
    put(out, "text_with_crc_added", bytes([3, 0]) + edited)
    put(out, "text_bad_value", bytes([3, 0]) + text.replace(b"slave=1\n", b"slave=300\n"))
    put(out, "text_unknown_name", bytes([3, 0]) + b"slave=2\nbogus=1\n")
    put(out, "torn", bytes([0, 0]) + config_file(text)[:-7])
    put(out, "small_buffer", bytes([0, 40]) + config_file(text))
    put(out, "save_text", bytes([8, 0]) + b"slave=5\nunit=1")
    put(out, "missing", bytes([4, 0]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gen", default=os.path.join(ROOT, "build/gen"),
                    help="directory of the generated plim_registers.h")
    ap.add_argument("--out", default=os.path.join(ROOT, "tests/fuzz/corpus"))
    args = ap.parse_args()
    cases = golden()
    det_seeds(os.path.join(args.out, "fuzz_det"), cases)
    frame_seeds(os.path.join(args.out, "fuzz_frame"), cases)
    modbus_seeds(os.path.join(args.out, "fuzz_modbus"))
    config_seeds(os.path.join(args.out, "fuzz_config"), args.gen)


if __name__ == "__main__":
    main()
