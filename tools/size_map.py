#!/usr/bin/env python3
"""Flash and static RAM of a linked image, per input object, from its GNU ld
map (-Wl,-Map).

Usage: size_map.py MAP [--table OBJ]

Reads the input sections the linker kept (what --gc-sections left) under
each output section: flash holds .text, .rodata, the init/fini and unwind
tables and .data's initial values; RAM holds .data and .bss (with .noinit).
Debug and comment sections count for neither. OBJ is the path of the
object counted apart (build/arm/obj/gen/plim_seq16_table.o), matched as
NAME below shortens it.

Prints, as "key value" lines for tools/size.sh:
  flash TOTAL      every kept input section (alignment padding included)
  ram TOTAL
  table BYTES      the --table object's flash (counted apart by the caller)
then the parts (core, tables, each device-layer file, the board, the
libraries) as
  part NAME FLASH RAM
and every object, largest flash first, as
  obj FLASH RAM NAME
with NAME shortened: firmware and tool objects by their path under
BUILD/arm/obj or BUILD/arm/img, library members as "libc.a(member)". Padding between input
sections ("*fill*") is counted under "(padding)".
"""

import argparse
import os
import re
import sys

FLASH_ONLY = {".text", ".init", ".fini", ".rodata", ".ARM.exidx", ".ARM.extab", ".eh_frame",
              ".init_array", ".fini_array", ".preinit_array", ".ctors", ".dtors"}
BOTH = {".data"}  # in flash (initial values) and in RAM
RAM_ONLY = {".bss", ".noinit", ".persistent", ".tbss", ".tdata"}

OUT = re.compile(r"^(\.[\w.]+)(?:\s+0x[0-9a-f]+\s+0x[0-9a-f]+.*)?$")
IN_FULL = re.compile(r"^ (\S+)\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$")
IN_TAIL = re.compile(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S.*)$")
IN_NAME = re.compile(r"^ (\S+)$")
FILL = re.compile(r"^ \*fill\*\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)")


def short(path: str) -> str:
    m = re.search(r"([^/]+\.a\([^)]+\))$", path)
    if m:
        return m.group(1)
    m = re.search(r"(?:^|/)arm/(?:obj|img)/(.+)$", path)
    if m:
        return m.group(1)
    return os.path.basename(path)


PARTS = ["core(firmware/src)", "tables(gen/)", "device/measure.c", "device/sensor.c",
         "device/config_store.c", "board(tools/size_board.c)", "libc,libgcc,start-up",
         "padding"]


def part(name: str) -> str:
    """Which part of the image an object (as short() names it) belongs to."""
    if name.startswith("firmware/src/"):
        return PARTS[0]
    if name.startswith("gen/"):
        return PARTS[1]
    if name.startswith("firmware/device/"):
        return "device/" + os.path.basename(name)[:-2] + ".c"
    if name.startswith("board"):
        return PARTS[5]
    if name == "(padding)":
        return PARTS[7]
    return PARTS[6]


def parse(path: str):
    """{object: [flash, ram]}, over the kept input sections.

    Merged sections (strings shared across objects: .rodata.str1.1) are
    listed with their size before merging and may overlap the next entry;
    each byte of an output section is given to one entry alone: an entry
    ends where the next one at a higher address starts, and starts where
    the one before it ended.
    """
    sections = []  # [name, start, size, [(addr, size, obj), ...]]
    started = False
    pending = None  # an input section name alone on its line
    with open(path) as fh:
        for line in fh:
            line = line.rstrip("\n")
            if not started:
                started = line.startswith("Linker script and memory map")
                continue
            m = OUT.match(line)
            if m:
                mm = re.match(r"^\S+\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)", line)
                start, size = (int(mm.group(1), 16), int(mm.group(2), 16)) if mm else (0, 0)
                sections.append([m.group(1), start, size, []])
                pending = None
                continue
            if not sections:
                continue
            entries = sections[-1][3]
            m = FILL.match(line)
            if m:
                entries.append((int(m.group(1), 16), int(m.group(2), 16), "(padding)"))
                continue
            m = IN_FULL.match(line)
            if m and m.group(1).startswith("."):
                entries.append((int(m.group(2), 16), int(m.group(3), 16), short(m.group(4))))
                pending = None
                continue
            m = IN_NAME.match(line)
            if m and m.group(1).startswith("."):
                pending = m.group(1)
                continue
            if pending:
                m = IN_TAIL.match(line)
                if m:
                    entries.append((int(m.group(1), 16), int(m.group(2), 16), short(m.group(3))))
                pending = None
    sizes = {}
    for name, sec_start, sec_size, entries in sections:
        if name in FLASH_ONLY:
            kind = (1, 0)
        elif name in BOTH:
            kind = (1, 1)
        elif name in RAM_ONLY:
            kind = (0, 1)
        else:
            continue
        sec_end = sec_start + sec_size
        covered = sec_start
        for i, (addr, size, obj) in enumerate(entries):
            if size == 0:
                continue
            end = min(addr + size, sec_end)
            for later, _, _ in entries[i + 1:]:
                if later > addr:
                    end = min(end, later)
                    break
            n = end - max(addr, covered)
            if n <= 0:
                continue
            covered = end
            f, r = sizes.setdefault(obj, [0, 0])
            sizes[obj] = [f + n * kind[0], r + n * kind[1]]
    return sizes


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map")
    ap.add_argument("--table", default=None, help="the object counted apart (its flash)")
    a = ap.parse_args(argv)
    sizes = parse(a.map)
    if not sizes:
        print(f"size_map: no input sections in {a.map}", file=sys.stderr)
        return 1
    flash = sum(f for f, _ in sizes.values())
    ram = sum(r for _, r in sizes.values())
    table = 0
    if a.table:
        key = short(a.table)
        table = sizes.get(key, [0, 0])[0]
    print(f"flash {flash}")
    print(f"ram {ram}")
    print(f"table {table}")
    parts = {}
    for name, (f, r) in sizes.items():
        if a.table and name == short(a.table):
            continue
        p = part(name)
        pf, pr = parts.get(p, (0, 0))
        parts[p] = (pf + f, pr + r)
    # a device-layer file of its own after the listed ones, so that every
    # byte is in some part
    extra = sorted(p for p in parts if p not in PARTS)
    for p in PARTS[:5] + extra + PARTS[5:]:
        if p in parts:
            print(f"part {p} {parts[p][0]} {parts[p][1]}")
    for name, (f, r) in sorted(sizes.items(), key=lambda kv: (-kv[1][0], kv[0])):
        if a.table and name == short(a.table):
            continue
        print(f"obj {f} {r} {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
