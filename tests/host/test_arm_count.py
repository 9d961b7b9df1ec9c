"""tools/arm_count.py: the instructions the Cortex-M7 build of plim_det_run()
executes, counted under qemu-arm (make size builds the program and the
plugin into build/arm/count).

The counter must tell profiles apart (a different profile, a different
count; the same profile, the same count), the ARM build must read what the
host build reads, and no profile of the measured sets may cost more than
the stated multiple of a typical tape profile of its N."""

import ctypes
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import arm_count  # noqa: E402


@pytest.fixture(scope="module")
def built():
    missing = [str(p) for p in (arm_count.ELF, arm_count.PLUGIN) if not p.exists()]
    if missing:
        pytest.skip(f"not built: {', '.join(missing)} (make size)")


def test_counts_tell_profiles_apart(built):
    a = arm_count.typical_profile(1, 1024, 0)
    b = arm_count.typical_profile(1, 1024, 1)
    long_ = arm_count.typical_profile(1, 4096, 0)
    flat = np.full(1024, 5000, dtype=np.uint16)
    short = a[:100]
    r = arm_count.count([a, b, a, long_, flat, short])
    c = [x["insns"] for x in r]
    assert c[0] == c[2], "the same profile twice: the same count"
    assert c[0] != c[1], "two different profiles: two counts"
    assert c[3] > c[0], "a profile of 4096 samples costs more than one of 1024"
    assert r[4]["ret"] != 0 and r[5]["ret"] != 0, "constant and too-short profiles are refused"
    assert 0 < c[5] < c[4] < c[0], "refusals cost little, a length check least"


def test_counts_repeat_across_runs(built):
    profs = [arm_count.typical_profile(1, 256, j) for j in range(3)]
    first = [x["insns"] for x in arm_count.count(profs)]
    second = [x["insns"] for x in arm_count.count(profs[::-1])]
    assert first == second[::-1]


def test_arm_build_reads_as_the_host_build(built):
    native = pytest.importorskip("plim.native")
    try:
        lib = native.Library()
    except native.LibraryError as e:
        pytest.skip(str(e))
    det = native.Detector(lib, degree=16, ident=0, pitch_um=1000)
    profs = [arm_count.typical_profile(1, n, j) for n in (256, 1024, 4096) for j in range(6)]
    profs += [arm_count.non_tape_profile(1, k, kind, 1024, 0, arm_count.other_id_polys())
              for k, kind in enumerate(arm_count.NON_TAPE_KINDS)]
    arm = arm_count.count(profs)
    r = det._core_res
    for p, got in zip(profs, arm):
        a = np.ascontiguousarray(p, dtype=np.uint16)
        rc = lib.c.plim_det_run(ctypes.byref(det.cfg), ctypes.c_void_p(a.ctypes.data),
                                ctypes.c_uint32(len(a)), det._work,
                                ctypes.c_size_t(len(det._work)), ctypes.byref(r))
        want = {"ret": rc, "status": r.status, "valid": r.valid,
                "position_q16": r.position_q16, "bits": r.bits}
        assert {k: got[k] for k in want} == want
    assert sum(x["valid"] for x in arm) >= 16, "most typical profiles read valid"


def test_worst_case_within_the_bound(built):
    rep = arm_count.measure(seed=1)
    worst = rep["worst"]
    assert worst["ratio"] <= arm_count.BOUND, (
        f"{worst['what']} costs {worst['ratio']:.2f} x the typical median of its N "
        f"(bound {arm_count.BOUND} x, docs/detector.md)")
    # the measured sets are those the docs state
    assert {e["n"] for e in rep["typical"]} >= set(arm_count.KIND_N)
    assert {e["kind"] for e in rep["non_tape"]} == set(arm_count.NON_TAPE_KINDS)
    assert len(rep["fuzz"]) >= 8
