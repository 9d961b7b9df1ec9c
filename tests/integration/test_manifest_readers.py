"""The two readers of tape manifests, plim-detect --tape (C) and
plim.manifest (Python), on the same manifests: both read a good one the
same way, and both refuse a bad one naming the file and the field (exit
status 2 for plim-detect: --tape is an option), never a default pitch."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from plim import manifest as mf
from plim import render
from plim.sequence import poly_for_id

ROOT = Path(__file__).resolve().parents[2]
DETECT = ROOT / "build" / "bin" / "plim-detect"

GOOD = {"family": 16, "id": 0, "polynomial": "0x1002D", "pitch_mm": 1.0}


def detect(*args, input=None):
    if not (DETECT.is_file() and os.access(DETECT, os.X_OK)):
        pytest.skip("build/bin/plim-detect is missing: run `make firmware` first")
    return subprocess.run([str(DETECT), *map(str, args)], input=input, capture_output=True,
                          text=True, timeout=60)


def write(tmp_path, obj, name="m.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


def without(*keys, **extra):
    m = {k: v for k, v in GOOD.items() if k not in keys}
    m.update(extra)
    return m


# (manifest, the field the message names)
BAD = [
    (without("pitch_mm"), "pitch"),                              # no pitch at all
    (without(pitch_mm="1"), "pitch_mm"),                          # not a number
    (without(pitch_mm=None), "pitch_mm"),
    (without(pitch_mm=True), "pitch_mm"),
    (without(pitch_um=900), "disagree"),                          # both, different
    (without(pitch_mm=0.3333), "whole number of um"),
    (without(pitch_mm=0.0), "pitch_mm"),
    (without(pitch_mm=200.0), "pitch_mm"),
    (without("pitch_mm", pitch_um="500"), "pitch_um"),
    (without("pitch_mm", pitch=1.0), "\"pitch\""),                # unknown field
    (without(pitch_in=0.04), "\"pitch_in\""),
    (without("family"), "family"),
    (without(family=16.5), "family"),
    (without(family="16"), "family"),
    (without(family=30), "family"),
    (without(id=1), "disagree"),                                  # id and polynomial
    (without("polynomial", id=5000), "\"id\""),
    (without("polynomial", id=-1), "\"id\""),
    (without("polynomial", id=1.5), "\"id\""),
    (without(polynomial=65581), "polynomial"),                    # a number, not "0x..."
    (without(polynomial="0x1002E"), "polynomial"),                # not primitive
    (without("id", "polynomial"), "\"id\" or \"polynomial\""),
    ([GOOD], "JSON object"),
    ("{\"family\": 16,", "JSON"),
    ("{\"family\": 16, \"id\": 0, \"pitch_mm\": 1, \"pitch_mm\": 2}", "twice"),
]


@pytest.mark.parametrize("obj,field", BAD, ids=[f"{i}-{f}" for i, (_o, f) in enumerate(BAD)])
def test_both_readers_refuse_naming_file_and_field(tmp_path, obj, field):
    path = write(tmp_path, obj)
    with pytest.raises(mf.ManifestError) as e:
        mf.read(str(path))
    assert str(path) in str(e.value) and field in str(e.value), str(e.value)
    p = detect("--tape", path, input="")
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert p.stderr.count("\n") == 1, p.stderr
    assert str(path) in p.stderr and field in p.stderr, p.stderr


def test_too_large_is_refused(tmp_path):
    big = dict(GOOD, segments_rule="x" * 70000)
    path = write(tmp_path, big)
    with pytest.raises(mf.ManifestError, match="64 KiB"):
        mf.read(str(path))
    p = detect("--tape", path, input="")
    assert p.returncode == 2 and "64 KiB" in p.stderr, p.stderr


def profile_at(pitch_um, ident=0, position_bits=30000.3):
    poly = poly_for_id(16, ident)
    sc = render.Scene(degree=16, poly=poly, n=1024, ppb=6.0, position_bits=position_bits,
                      cnr=60.0, pitch_mm=pitch_um / 1000.0)
    prof = render.render_profile(sc, np.random.default_rng(3))
    return " ".join(str(int(v)) for v in prof) + "\n"


@pytest.mark.parametrize("fields,pitch_um", [
    ({"pitch_mm": 0.5}, 500),
    ({"pitch_um": 500}, 500),
    ({"pitch_mm": 0.5, "pitch_um": 500}, 500),
    ({"pitch_mm": 0.25, "pitch_um": 250.0}, 250),
])
def test_both_readers_agree_on_the_pitch(tmp_path, fields, pitch_um):
    m = {"family": 16, "id": 1234, **fields}
    path = write(tmp_path, m)
    _obj, ref = mf.read(str(path))
    assert (ref.degree, ref.ident, ref.poly, ref.pitch_um) == (16, 1234, poly_for_id(16, 1234),
                                                               pitch_um)
    text = profile_at(pitch_um, ident=1234)
    p = detect("--tape", path, input=text)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    assert r["valid"] and abs(r["position_um"] - 30000.3 * pitch_um) < 0.05 * pitch_um, r


def test_every_field_plim_tape_writes_is_known_to_both(tmp_path):
    """plim tape's own manifest reads back in both readers; each field of
    plim.manifest.KNOWN_FIELDS is accepted by plim-detect, an unknown one is not."""
    pytest.importorskip("reportlab")
    from plim import tape as tp

    t = tp.plan(repair=(5250.0, 5300.0))
    out = str(tmp_path / "patch.pdf")
    tp.write(t, out)
    man = tp.manifest_path(out)
    obj, ref = mf.read(man)
    assert set(obj) <= mf.KNOWN_FIELDS
    assert (ref.degree, ref.ident, ref.pitch_um) == (16, 0, 1000)
    assert detect("--tape", man, input="").returncode == 0
    for key in sorted(mf.KNOWN_FIELDS - set(mf.TAPE_FIELDS)):
        path = write(tmp_path, dict(GOOD, **{key: 1}), name="k.json")
        p = detect("--tape", path, input="")
        assert p.returncode == 0, (key, p.stderr)
        mf.read(str(path))
    path = write(tmp_path, dict(GOOD, colour="red"), name="k.json")
    assert detect("--tape", path, input="").returncode == 2


def test_detect_pitch_mm_is_pitch_um(tmp_path):
    text = profile_at(500)
    a = detect("--pitch-mm", "0.5", input=text)
    b = detect("--pitch-um", "500", input=text)
    assert a.returncode == b.returncode == 0, a.stderr + b.stderr
    assert a.stdout == b.stdout and json.loads(a.stdout)["valid"]
    for args in (["--pitch-mm", "0.5", "--pitch-um", "500"],
                 ["--pitch-um", "500", "--pitch-mm", "0.5"]):
        p = detect(*args, input=text)
        assert p.returncode == 2 and "not both" in p.stderr
    for bad in ("0.3333", "0", "abc", "101"):
        p = detect("--pitch-mm", bad, input=text)
        assert p.returncode == 2 and "--pitch-mm" in p.stderr, bad


def test_detect_option_pitch_overrides_the_manifest(tmp_path):
    path = write(tmp_path, without("pitch_mm"))
    text = profile_at(500)
    p = detect("--tape", path, "--pitch-mm", "0.5", input=text)   # no pitch there: given here
    assert p.returncode == 0, p.stderr
    assert abs(json.loads(p.stdout)["position_um"] - 30000.3 * 500) < 25
