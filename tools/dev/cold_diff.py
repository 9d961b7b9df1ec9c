#!/usr/bin/env python3
"""Every cold reading of the benchmark's profiles, to compare two builds
(development aid).

    .venv/bin/python tools/dev/cold_diff.py dump --lib LIB.so --out A.json [--seed S]
                                                 [--cases 2000] [--distractors 10000]
    .venv/bin/python tools/dev/cold_diff.py compare A.json B.json

`dump` runs plim_det_run() of the library LIB.so (any build of the core,
older ones included: only the fields that every build of plim_det_result_t
has at its start are read) on the accuracy cases and the non-tape profiles
of tools/bench_detector.py (same seed, same profiles) and writes every
field of every result. `compare` says how many results differ, and lists
the first ones. Exit status 0 when identical, 1 when not, 2 for bad
options.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
sys.path.insert(0, str(REPO / "host"))

import bench_detector as B  # noqa: E402
from plim import render  # noqa: E402

#: the leading fields of plim_det_result_t, common to every build
FIELDS = [("status", ctypes.c_int32), ("valid", ctypes.c_uint8), ("reverse", ctypes.c_uint8),
          ("position_q16", ctypes.c_int64), ("position_nm", ctypes.c_int64),
          ("bit_index", ctypes.c_int32), ("ppb_q16", ctypes.c_uint32),
          ("quality_q16", ctypes.c_uint32), ("bits", ctypes.c_uint32),
          ("erased", ctypes.c_uint32), ("errors", ctypes.c_uint32), ("edges", ctypes.c_uint32),
          ("resid_q16", ctypes.c_uint32), ("false_log2_q16", ctypes.c_int32),
          ("margin", ctypes.c_uint32)]


class Prefix(ctypes.Structure):
    _fields_ = FIELDS


def dump(a) -> int:
    lib = ctypes.CDLL(str(Path(a.lib).resolve()))
    lib.plim_seq_sizeof.restype = ctypes.c_size_t
    lib.plim_det_sizeof_config.restype = ctypes.c_size_t
    lib.plim_det_sizeof_result.restype = ctypes.c_size_t
    lib.plim_det_work_bytes.restype = ctypes.c_size_t
    lib.plim_det_work_bytes.argtypes = [ctypes.c_uint32]
    seq = ctypes.create_string_buffer(lib.plim_seq_sizeof())
    if lib.plim_seq_init(seq, B.DEGREE, ctypes.c_uint32(B.POLY)) != 0:
        print("cold_diff: plim_seq_init failed", file=sys.stderr)
        return 1
    cfg = ctypes.create_string_buffer(lib.plim_det_sizeof_config())
    lib.plim_det_config_default(cfg, seq)
    res = ctypes.create_string_buffer(max(lib.plim_det_sizeof_result(), ctypes.sizeof(Prefix)))
    work = ctypes.create_string_buffer(lib.plim_det_work_bytes(4096) + 8)
    out = []

    def run(label, prof):
        p = np.ascontiguousarray(prof, dtype=np.uint16)
        rc = lib.plim_det_run(cfg, ctypes.c_void_p(p.ctypes.data), ctypes.c_uint32(len(p)),
                              work, ctypes.c_size_t(len(work)), res)
        r = Prefix.from_buffer_copy(res.raw[:ctypes.sizeof(Prefix)])
        out.append([label, rc] + [getattr(r, f) for f, _ in FIELDS])

    for i in range(a.cases):
        run(f"case {i}", B.make_case(a.seed, i)[1])
    kinds = B.distractor_kinds()
    per = [a.distractors // len(kinds) + (1 if k < a.distractors % len(kinds) else 0)
           for k in range(len(kinds))]
    polys16 = B.other_id_polys()
    marker_polys = {m: [int(p) for p in B.primitive_polys(m)] for m in B.MARKER_FAMILIES}
    for ki, (kind, count) in enumerate(zip(kinds, per)):
        for j in range(count):
            run(f"{kind} {j}", B.make_distractor(a.seed, ki, kind, j, polys16, marker_polys)[0])
    Path(a.out).write_text(json.dumps({"lib": str(a.lib), "seed": a.seed,
                                       "fields": ["label", "rc"] + [f for f, _ in FIELDS],
                                       "rows": out}) + "\n")
    valid = sum(1 for r in out if r[3])
    print(f"cold_diff: {len(out)} profiles, {valid} valid, written to {a.out}")
    return 0


def compare(a) -> int:
    x, y = (json.loads(Path(p).read_text()) for p in (a.a, a.b))
    if len(x["rows"]) != len(y["rows"]) or x["seed"] != y["seed"]:
        print(f"cold_diff: different sets ({len(x['rows'])} and {len(y['rows'])} profiles, "
              f"seeds {x['seed']} and {y['seed']})")
        return 1
    diff = [(p, q) for p, q in zip(x["rows"], y["rows"]) if p != q]
    for p, q in diff[:20]:
        print(f"  {p[0]}: {dict(zip(x['fields'][1:], p[1:]))}")
        print(f"  {' ' * len(q[0])}  {dict(zip(y['fields'][1:], q[1:]))}")
    print(f"cold_diff: {len(diff)} of {len(x['rows'])} results differ "
          f"({a.a} against {a.b})")
    return 1 if diff else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("dump")
    d.add_argument("--lib", required=True)
    d.add_argument("--out", required=True)
    d.add_argument("--seed", type=int, default=1)
    d.add_argument("--cases", type=int, default=2000)
    d.add_argument("--distractors", type=int, default=10000)
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    a = ap.parse_args(argv)
    if a.cmd == "dump":
        if a.cases < 0 or a.distractors < 0 or a.seed < 0:
            ap.error("--cases, --distractors and --seed must be >= 0")
        return dump(a)
    return compare(a)


if __name__ == "__main__":
    sys.exit(main())
