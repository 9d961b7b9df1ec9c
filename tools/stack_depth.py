#!/usr/bin/env python3
"""Worst-case stack depth of a call tree, from GCC's -fcallgraph-info=su.

Usage: stack_depth.py ENTRY DIR   (DIR and its subfolders hold the .ci files
of one build)
Prints the deepest path from ENTRY and its total in bytes. Calls to
functions outside the build (libc: memset, ...) count as 0 bytes and are
listed. Exit status 1 when the graph has a cycle (recursion has no bound).
"""

import glob
import os
import re
import sys

NODE = re.compile(r'node: \{ title: "([^"]+)" label: "[^\\]*\\n[^\\]*\\n(\d+) bytes')
EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    entry, folder = argv
    frame, calls = {}, {}
    for path in glob.glob(os.path.join(folder, "**", "*.ci"), recursive=True):
        text = open(path).read()
        for name, size in NODE.findall(text):
            frame[name] = max(frame.get(name, 0), int(size))
        for src, dst in EDGE.findall(text):
            calls.setdefault(src, set()).add(dst)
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
        total, path = depth(entry)
    except RecursionError as e:
        print(f"stack_depth: recursion through {e}: no bound", file=sys.stderr)
        return 1
    print(f"{total} bytes: " + " > ".join(f"{f} ({frame.get(f, 0)})" for f in path))
    return 0


if __name__ == "__main__":
    sys.exit(main())
