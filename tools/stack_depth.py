#!/usr/bin/env python3
"""Worst-case stack depth of a call tree, from GCC's -fcallgraph-info=su.

Usage: stack_depth.py ENTRY DIR [--elf IMAGE] [--indirect FUNC]...
(DIR and its subfolders hold the .ci files of one build)

Prints the deepest path from ENTRY and its total in bytes. With --elf, the
functions the .ci files do not describe (libc, libgcc: memset, snprintf,
...) are read from the linked image's disassembly: their frame is every
push, stmdb sp!, vpush, sub sp and store to [sp, #-N]! in the body added
up (an upper bound where paths push apart), their callees every bl, and
every b to a function's start (a tail call, counted as a call); a symbol at
a function's address (an alias: --defsym) calls that function. Calls
through a register in those functions are not followed. Without --elf they
count 0 bytes. Calls through a pointer are GCC's "__indirect_call":
--indirect names the functions they may reach (the board's port), else it
counts 0 bytes. Whatever still counts 0 for want of a figure is listed
after the path ("not counted: ..."). Exit status 1 when the graph has a
cycle (recursion has no bound).
"""

import argparse
import glob
import os
import re
import subprocess
import sys

NODE = re.compile(r'node: \{ title: "([^"]+)" label: "[^\\"]*\\n[^\\"]*\\n(\d+) bytes')
EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
INDIRECT = "__indirect_call"

FUNC = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
INSN = re.compile(r"^\s*([0-9a-f]+):\s+(\S+)\s*(.*)$")
CALL = re.compile(r"^(?:bl|blx|b|b\.w|b\.n)$")
TARGET = re.compile(r"^([0-9a-f]+)\s+<([^>+]+)>")
REGS = re.compile(r"\{([^}]*)\}")


def count_regs(text: str) -> int:
    m = REGS.search(text)
    if not m:
        return 0
    n = 0
    for part in m.group(1).split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            n += int(b.strip()[1:]) - int(a.strip()[1:]) + 1
        elif part:
            n += 1
    return n


def elf_graph(elf: str, objdump: str):
    """{function: frame bytes}, {function: callees} of every function in elf;
    a symbol at the same address as a function (an alias, --defsym) calls it."""
    text = subprocess.run([objdump, "-d", "--no-show-raw-insn", elf], check=True,
                          capture_output=True, text=True).stdout
    frame, calls, at = {}, {}, {}
    name = None
    for line in text.splitlines():
        m = FUNC.match(line)
        if m:
            name = m.group(2)
            at[int(m.group(1), 16)] = name
            frame[name], calls[name] = 0, set()
            continue
        m = INSN.match(line)
        if not m or name is None:
            continue
        op, args = m.group(2), m.group(3)
        if op in ("push", "push.w") or (op in ("stmdb", "stmdb.w") and args.startswith("sp!")):
            frame[name] += 4 * count_regs(args)
            continue
        if op == "vpush":
            regs = count_regs(args)
            frame[name] += (8 if "d" in REGS.search(args).group(1) else 4) * regs
            continue
        sm = re.match(r"^sp,\s*(?:sp,\s*)?#(\d+)", args)
        if op in ("sub", "sub.w", "subw") and sm:
            frame[name] += int(sm.group(1))
            continue
        wb = re.search(r"\[sp, #-(\d+)\]!", args)
        if wb:
            frame[name] += int(wb.group(1))
            continue
        if CALL.match(op):
            t = TARGET.match(args)
            if t and not args.startswith("r"):
                calls[name].add(t.group(2))
    nm = objdump[: -len("objdump")] + "nm" if objdump.endswith("objdump") else "nm"
    syms = subprocess.run([nm, elf], check=True, capture_output=True, text=True).stdout
    for line in syms.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] not in frame:
            label = at.get(int(parts[0], 16) & ~1)
            if label:
                frame[parts[2]], calls[parts[2]] = 0, {label}
    return frame, calls


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="worst-case stack depth from -fcallgraph-info")
    ap.add_argument("entry")
    ap.add_argument("folder")
    ap.add_argument("--elf", help="linked image: frames and calls of functions outside the .ci files")
    ap.add_argument("--objdump", default="arm-none-eabi-objdump")
    ap.add_argument("--indirect", action="append", default=[],
                    help="a function a call through a pointer may reach (repeat)")
    a = ap.parse_args(sys.argv[1:] if argv is None else argv)
    frame, calls = {}, {}
    for path in glob.glob(os.path.join(a.folder, "**", "*.ci"), recursive=True):
        text = open(path).read()
        for name, size in NODE.findall(text):
            frame[name] = max(frame.get(name, 0), int(size))
        for src, dst in EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
    if a.indirect:
        calls.setdefault(INDIRECT, set()).update(a.indirect)
        frame.setdefault(INDIRECT, 0)
    if a.elf:
        eframe, ecalls = elf_graph(a.elf, a.objdump)
        for name in set(eframe) - set(frame):
            frame[name] = eframe[name]
            calls.setdefault(name, set()).update(ecalls[name])
    outside = set()
    memo, active = {}, set()

    def depth(f):
        if f in memo:
            return memo[f]
        if f in active:
            raise RecursionError(f)
        active.add(f)
        if f not in frame:
            outside.add(f)
        best, path = 0, []
        for g in sorted(calls.get(f, ())):
            d, p = depth(g)
            if d > best:
                best, path = d, p
        active.discard(f)
        memo[f] = (frame.get(f, 0) + best, [f] + path)
        return memo[f]

    try:
        total, path = depth(a.entry)
    except RecursionError as e:
        print(f"stack_depth: recursion through {e}: no bound", file=sys.stderr)
        return 1
    line = f"{total} bytes: " + " > ".join(f"{f} ({frame.get(f, 0)})" for f in path)
    if outside:
        line += "; not counted: " + ", ".join(sorted(outside))
    print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
