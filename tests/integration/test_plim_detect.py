"""Black-box tests of build/bin/plim-detect against docs/conventions.md section 5.

Every expectation comes from docs/conventions.md or from the renderer's exact ground truth
(plim.render.Scene.truth()); the binary is run as a subprocess, as a user
would run it.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plim import sequence as sq
from plim.render import DISTRACTOR_KINDS, Scene, render_distractor, render_profile

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"

DEFAULT_PITCH_UM = 1000.0
POS_TOL_BITS = 0.05
PPB_TOL = 0.02
REQUIRED = ("valid", "position_um", "bit_index", "ppb", "direction", "quality",
            "bits", "errors", "status")


# --------------------------------------------------------------------------
# helpers


@pytest.fixture(scope="module")
def detect():
    """Run plim-detect: detect(*args, input=str|None) -> CompletedProcess."""
    if not (BIN.is_file() and os.access(BIN, os.X_OK)):
        pytest.skip(f"{BIN.relative_to(ROOT)} is missing: run `make firmware` first")

    def run(*args, input=None, timeout=30):
        return subprocess.run([str(BIN), *map(str, args)], input=input,
                              capture_output=True, text=True, timeout=timeout)
    return run


def line_of(profile, sep=" "):
    return sep.join(str(int(v)) for v in profile)


def readings(stdout):
    """One parsed JSON object per non-empty output line."""
    return [json.loads(s) for s in stdout.splitlines() if s.strip()]


def is_int(x):
    return isinstance(x, int) and not isinstance(x, bool)


def is_num(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_types(r):
    """docs/conventions.md section 5: the fields every object carries, with their types."""
    for f in REQUIRED:
        assert f in r, f"field {f!r} missing from {r}"
    assert isinstance(r["valid"], bool)
    assert isinstance(r["status"], str) and r["status"]
    assert is_num(r["quality"]) and 0.0 <= r["quality"] <= 1.0
    assert is_int(r["bits"]) and r["bits"] >= 0
    assert is_int(r["errors"]) and 0 <= r["errors"] <= max(r["bits"], 0)
    assert r["valid"] == (r["status"] == "ok"), r
    if r["valid"]:
        assert is_num(r["position_um"])
        assert is_int(r["bit_index"])
        assert is_num(r["ppb"]) and r["ppb"] > 0
        assert r["direction"] in ("forward", "reverse")
    else:
        assert r["position_um"] is None or is_num(r["position_um"])
        assert r["bit_index"] is None or is_int(r["bit_index"])
        assert r["ppb"] is None or is_num(r["ppb"])
        assert r["direction"] in (None, "forward", "reverse")


def check_against_truth(r, scene, pitch_um=DEFAULT_PITCH_UM):
    t = scene.truth()
    check_types(r)
    assert r["valid"], f"clean in-envelope profile not valid: {r} (truth {t})"
    assert r["status"] == "ok"
    err_bits = r["position_um"] / pitch_um - t["position_bits"]
    assert abs(err_bits) <= POS_TOL_BITS, (
        f"position {r['position_um']} um vs truth {t['position_bits'] * pitch_um} um "
        f"({err_bits:+.4f} bit)")
    assert r["bit_index"] == t["bit_index"]
    assert r["direction"] == t["direction"]
    assert abs(r["ppb"] / t["ppb"] - 1.0) <= PPB_TOL, (r["ppb"], t["ppb"])


def bad_option(proc, name):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout.strip() == "", "no reading may be printed on a bad option"
    assert name in proc.stderr, f"stderr does not name {name!r}: {proc.stderr!r}"


# --------------------------------------------------------------------------
# profiles with ground truth (rendered once per module)


CLEAN_SCENES = [
    Scene(n=1024, ppb=6.3, position_bits=30000.37, reverse=False),
    Scene(n=1024, ppb=6.3, position_bits=1234.62, reverse=True),
    Scene(n=1024, ppb=6.3, position_bits=51789.45, reverse=False, cnr=50.0),
    Scene(n=1024, ppb=6.3, position_bits=7777.55, reverse=True, cnr=50.0),
    Scene(n=512, ppb=4.0, position_bits=64000.3, reverse=True, cnr=50.0),
    Scene(n=2048, ppb=9.5, position_bits=200.6, reverse=False, cnr=50.0),
]


@pytest.fixture(scope="module")
def clean():
    rng = np.random.default_rng(20240501)
    return [(s, render_profile(s, rng)) for s in CLEAN_SCENES]


@pytest.fixture(scope="module")
def clean_file(tmp_path_factory, clean):
    """The clean profiles in one file, with all three separators, blank and
    comment lines interleaved. Returns (path, text)."""
    seps = [" ", ",", "\t", " ", " ", " "]
    out = ["# plim-detect integration test profiles", ""]
    for i, ((_, prof), sep) in enumerate(zip(clean, seps)):
        out.append(line_of(prof, sep))
        out.append("# comment after profile %d" % i if i % 2 == 0 else "")
        if i == 2:
            out.append("   ")
            out.append("  # indented comment")
    text = "\n".join(out) + "\n"
    path = tmp_path_factory.mktemp("profiles") / "clean.txt"
    path.write_text(text)
    return path, text


# --------------------------------------------------------------------------
# clean profiles: file, stdin, pitch


def test_clean_profiles_from_file(detect, clean, clean_file):
    path, _ = clean_file
    p = detect(path)
    assert p.returncode == 0, p.stderr
    rs = readings(p.stdout)
    assert len(rs) == len(clean), "one object per profile line, comments/blanks skipped"
    for r, (scene, _) in zip(rs, clean):
        check_against_truth(r, scene)


@pytest.mark.parametrize("args", [["-"], []], ids=["dash", "no-file-argument"])
def test_clean_profiles_from_stdin(detect, clean, clean_file, args):
    path, text = clean_file
    p = detect(*args, input=text)
    assert p.returncode == 0, p.stderr
    rs = readings(p.stdout)
    assert len(rs) == len(clean)
    for r, (scene, _) in zip(rs, clean):
        check_against_truth(r, scene)
    assert rs == readings(detect(path).stdout), "stdin and file must read alike"


def test_pitch_um_scales_position(detect, clean, clean_file):
    path, _ = clean_file
    base = readings(detect(path).stdout)
    p = detect("--pitch-um", 500, path)
    assert p.returncode == 0, p.stderr
    half = readings(p.stdout)
    assert len(half) == len(clean)
    for r, b, (scene, _) in zip(half, base, clean):
        check_against_truth(r, scene, pitch_um=500.0)
        assert r["bit_index"] == b["bit_index"]
        assert abs(r["position_um"] - b["position_um"] / 2.0) <= 0.002


# --------------------------------------------------------------------------
# sequence selection


def _other_scene(degree, ident, **kw):
    return Scene(degree=degree, poly=sq.poly_for_id(degree, ident), **kw)


OTHER = [
    (16, 1234, dict(n=1024, ppb=6.3, position_bits=4321.4, reverse=False, cnr=50.0)),
    (16, 2047, dict(n=1024, ppb=5.0, position_bits=65000.6, reverse=True, cnr=50.0)),
    (10, 17, dict(n=1024, ppb=6.3, position_bits=500.35, reverse=False, cnr=50.0)),
    (7, 6, dict(n=512, ppb=4.2, position_bits=60.3, reverse=True)),
]


@pytest.mark.parametrize("degree,ident,kw", OTHER, ids=[f"M{m}-ID{k}" for m, k, _ in OTHER])
def test_degree_id_and_poly_select_sequence(detect, degree, ident, kw):
    scene = _other_scene(degree, ident, **kw)
    text = line_of(render_profile(scene, np.random.default_rng(ident))) + "\n"
    for args in (["--degree", degree, "--id", ident],
                 ["--degree", degree, "--poly", hex(scene.poly)]):
        p = detect(*args, input=text)
        assert p.returncode == 0, (args, p.stderr)
        (r,) = readings(p.stdout)
        check_against_truth(r, scene)
    # told the default tape instead, it must not read this profile
    (r,) = readings(detect(input=text).stdout)
    check_types(r)
    assert not r["valid"], f"family {degree} ID {ident} profile read as the default tape: {r}"


def test_poly_alone_default_family(detect, clean):
    scene, prof = clean[0]
    p = detect("--poly", "0x1002D", input=line_of(prof) + "\n")
    assert p.returncode == 0, p.stderr
    (r,) = readings(p.stdout)
    check_against_truth(r, scene)


@pytest.mark.parametrize("degree,ident", [(10, 17), (7, 6)])
def test_poly_alone_implies_degree(detect, degree, ident):
    scene = _other_scene(degree, ident, n=512, ppb=4.2, position_bits=60.3)
    p = detect("--poly", hex(scene.poly), input=line_of(render_profile(scene)) + "\n")
    assert p.returncode == 0, p.stderr
    (r,) = readings(p.stdout)
    check_against_truth(r, scene)


@pytest.mark.parametrize("ident", [1, 777, 2047])
def test_default_profile_not_valid_for_other_id(detect, clean, clean_file, ident):
    path, _ = clean_file
    p = detect("--degree", 16, "--id", ident, path)
    assert p.returncode == 0, p.stderr
    rs = readings(p.stdout)
    assert len(rs) == len(clean)
    for r in rs:
        check_types(r)
        assert not r["valid"], f"ID 0 profile read as family 16 ID {ident}: {r}"


def test_tape_manifest_like_pitch_500(detect, clean, clean_file, tmp_path):
    path, _ = clean_file
    manifest = tmp_path / "tape.json"
    manifest.write_text(json.dumps({"family": 16, "id": 0, "polynomial": "0x1002D",
                                    "pitch_mm": 0.5, "start_bit": 1000, "bits": 2000}))
    p = detect("--tape", manifest, path)
    assert p.returncode == 0, p.stderr
    rs = readings(p.stdout)
    assert len(rs) == len(clean)
    for r, (scene, _) in zip(rs, clean):
        check_against_truth(r, scene, pitch_um=500.0)
    assert rs == readings(detect("--pitch-um", 500, path).stdout)


def test_tape_manifest_selects_sequence(detect, tmp_path):
    scene = _other_scene(16, 1234, n=1024, ppb=6.3, position_bits=4321.4, cnr=50.0)
    text = line_of(render_profile(scene, np.random.default_rng(7))) + "\n"
    manifest = tmp_path / "tape.json"
    manifest.write_text(json.dumps({"family": 16, "id": 1234,
                                    "polynomial": "0x%X" % scene.poly, "pitch_mm": 1.0}))
    (r,) = readings(detect("--tape", manifest, input=text).stdout)
    check_against_truth(r, scene)


# --------------------------------------------------------------------------
# malformed lines


def test_malformed_lines_in_place(detect, clean):
    good = [str(int(v)) for v in clean[0][1]]
    scene = clean[0][0]

    def with_token(tok):
        t = list(good)
        t[10] = tok
        return " ".join(t)

    lines = [
        ("good", " ".join(good)),
        ("bad", with_token("12a")),              # non-numeric
        ("comment", "# between"),
        ("bad", with_token("70000")),            # above 65535
        ("good", " ".join(good)),
        ("bad", with_token("-5")),               # negative
        ("blank", ""),
        ("bad", " ".join(good[:50])),            # too short
        ("bad", " ".join(good * 5)),             # 5120 > 4096 samples
        ("good", " ".join(good)),
    ]
    text = "\n".join(s for _, s in lines) + "\n"
    p = detect(input=text)
    assert p.returncode == 1, "a malformed line gives exit status 1 at the end"
    rs = readings(p.stdout)
    kinds = [k for k, _ in lines if k in ("good", "bad")]
    assert len(rs) == len(kinds), "one object per profile line, malformed ones in place"
    for (kind, r) in zip(kinds, rs):
        check_types(r)
        if kind == "good":
            check_against_truth(r, scene)
        else:
            assert r["valid"] is False and r["status"] == "bad_input", r
            assert r["position_um"] is None and r["bit_index"] is None
    for lineno, (kind, _) in enumerate(lines, start=1):
        named = re.search(rf"\bline {lineno}\b", p.stderr) is not None
        assert named == (kind == "bad"), f"line {lineno} ({kind}): stderr {p.stderr!r}"


def test_nul_and_control_bytes_make_the_line_bad_input(detect, clean, tmp_path):
    """A NUL cut the C string short: the samples before it were read as a
    whole profile. Every control byte but tab, CR and LF makes the line bad
    input; the other lines are still read."""
    scene, prof = clean[0]
    good = line_of(prof)
    cut = good.index(" ", len(good) * 3 // 4)  # 3/4 of the samples: still a profile
    lines = [good, good[:cut] + "\0" + good[cut:], good, "\x01" + good, good + "\x7f",
             "\0", good.replace(" ", "\t")]
    f = tmp_path / "p.txt"
    f.write_bytes(("\n".join(lines) + "\n").encode())
    p = detect(f)
    assert p.returncode == 1
    rs = readings(p.stdout)
    assert [r["status"] == "bad_input" for r in rs] == [False, True, False, True, True, True, False]
    for r, kind in zip(rs, ("good", "bad", "good", "bad", "bad", "bad", "good")):
        if kind == "good":
            check_against_truth(r, scene)
    assert f"line 2: byte {cut + 1} is a control character (0x00)" in p.stderr
    assert "line 4: byte 1 is a control character (0x01)" in p.stderr
    assert f"line 5: byte {len(good) + 1} is a control character (0x7f)" in p.stderr
    assert "line 6: byte 1 is a control character (0x00)" in p.stderr


def test_zero_padded_decimal_samples(detect, clean):
    scene, prof = clean[0]
    p = detect(input=" ".join("%05d" % int(v) for v in prof) + "\n")
    assert p.returncode == 0, p.stderr
    (r,) = readings(p.stdout)
    check_against_truth(r, scene)


# --------------------------------------------------------------------------
# bad options


@pytest.mark.parametrize("args,name", [
    (["--frobnicate"], "--frobnicate"),
    (["--degree", "6"], "--degree"),
    (["--degree", "25"], "--degree"),
    (["--degree", "16", "--id", "5000"], "ID"),
    (["--id", "18", "--degree", "7"], "ID"),
    (["--pitch-um", "0"], "--pitch-um"),
], ids=["unknown", "degree6", "degree25", "id5000-M16", "id18-M7", "pitch0"])
def test_bad_options(detect, clean, args, name):
    p = detect(*args, input=line_of(clean[0][1]) + "\n")
    bad_option(p, name)
    assert "usage" in p.stderr.lower()


@pytest.mark.parametrize("degree,ident", [(16, 5000), (7, 18)])
def test_bad_id_names_the_range(detect, degree, ident):
    p = detect("--degree", degree, "--id", ident, input="")
    bad_option(p, "--id")
    assert f"0..{sq.family_size(degree) - 1}" in p.stderr


def test_two_input_files(detect, clean_file, tmp_path):
    path, _ = clean_file
    other = tmp_path / "second.txt"
    other.write_text("")
    bad_option(detect(path, other), str(other))


def test_missing_file(detect, tmp_path):
    missing = tmp_path / "no-such-profiles.txt"
    bad_option(detect(missing), str(missing))


def test_help(detect):
    p = detect("--help")
    assert p.returncode == 0
    assert "usage" in p.stdout.lower()
    for opt in ("--tape", "--degree", "--id", "--poly", "--pitch-um"):
        assert opt in p.stdout


# --------------------------------------------------------------------------
# not tape


def test_distractors_never_valid(detect):
    rng = np.random.default_rng(99)
    profs = []
    for kind in DISTRACTOR_KINDS:
        for n in (128, 700, 2048, 4096):
            profs.append(render_distractor(kind, rng, n))
    p = detect(input="\n".join(line_of(x) for x in profs) + "\n")
    assert p.returncode == 0, p.stderr
    rs = readings(p.stdout)
    assert len(rs) == len(profs)
    for r in rs:
        check_types(r)
        assert not r["valid"], r
        assert r["position_um"] is None and r["bit_index"] is None


@pytest.mark.parametrize("value,statuses", [
    (30000, {"flat"}), (0, {"flat"}), (65535, {"flat", "saturated"})])
def test_constant_lines(detect, value, statuses):
    p = detect(input=" ".join([str(value)] * 1024) + "\n")
    assert p.returncode == 0, p.stderr
    (r,) = readings(p.stdout)
    check_types(r)
    assert not r["valid"]
    assert r["status"] in statuses, r


# --------------------------------------------------------------------------
# marker mode


def _marker_profile(k, reverse=False):
    scene = Scene(degree=7, poly=int(sq.primitive_polys(7)[k]), n=512, ppb=4.2,
                  position_bits=60.3, cnr=math.inf, reverse=reverse)
    return scene, render_profile(scene)


def _check_marker(m, n):
    for f in ("id", "degree", "first_sample", "last_sample"):
        assert is_int(m[f]), m
    assert 0 <= m["first_sample"] <= m["last_sample"] < n, m


@pytest.mark.parametrize("k", [5, 11])
def test_markers_find_family_7_id(detect, k):
    scene, prof = _marker_profile(k)
    p = detect("--markers", 7, input=line_of(prof) + "\n")
    assert p.returncode == 0, p.stderr
    ms = readings(p.stdout)
    assert ms, "no marker found"
    for m in ms:
        _check_marker(m, scene.n)
    assert any(m["id"] == k and m["degree"] == 7 for m in ms), ms


def test_markers_id_list_restricts(detect):
    k = 11
    scene, prof = _marker_profile(k)
    text = line_of(prof) + "\n"
    p = detect("--markers", "7:3,4", input=text)
    assert p.returncode == 0, p.stderr
    ms = readings(p.stdout)
    assert all(m["id"] in (3, 4) for m in ms), ms
    assert not any(m["id"] == k for m in ms)
    p = detect("--markers", f"7:3,{k}", input=text)
    ms = readings(p.stdout)
    assert any(m["id"] == k and m["degree"] == 7 for m in ms), ms
    assert all(m["id"] in (3, k) for m in ms), ms


def test_markers_none_in_noise(detect):
    rng = np.random.default_rng(5)
    text = "\n".join(line_of(render_distractor("noise", rng, 512)) for _ in range(4)) + "\n"
    p = detect("--markers", 7, input=text)
    assert p.returncode == 0, p.stderr
    assert readings(p.stdout) == []


def test_version_is_the_firmware_version(detect):
    """plim-detect --version: the version of firmware/device/plim_version.h,
    the one plim-sensor reports."""
    header = (ROOT / "firmware" / "device" / "plim_version.h").read_text()
    major = re.search(r"#define PLIM_FW_MAJOR (\d+)u", header).group(1)
    minor = re.search(r"#define PLIM_FW_MINOR (\d+)u", header).group(1)
    p = detect("--version")
    assert p.returncode == 0 and p.stderr == ""
    assert p.stdout == f"plim-detect {major}.{minor}\n"
    assert "--version" in detect("--help").stdout and "--pitch-mm" in detect("--help").stdout
