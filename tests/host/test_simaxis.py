"""host/plim/simaxis.py: the simulated axis's parameters and trajectory."""

import math

import pytest

from plim import simaxis


def test_defaults():
    p = simaxis.parse_spec("")
    assert p == {
        "n": 1024, "ppb": 5.0, "start_mm": 1000.0, "amp_mm": 50.0, "period_s": 10.0,
        "degree": 16, "id": 0, "pitch_um": 1000.0, "reverse": 0, "cnr": 60.0,
        "blur": 0.3, "level": 0.6, "black": 0.2, "exposure_us": 500.0, "seed": 1, "dirt": 0.0,
    }
    assert isinstance(p["n"], int) and isinstance(p["ppb"], float)
    assert simaxis.true_direction(p) == "forward"


def test_values_and_types():
    p = simaxis.parse_spec(" n = 2048 ,ppb=8,reverse=1,start_mm=2e4,seed=18446744073709551615,")
    assert p["n"] == 2048 and p["ppb"] == 8.0 and p["start_mm"] == 20000.0
    assert p["seed"] == 2**64 - 1
    assert simaxis.true_direction(p) == "reverse"


@pytest.mark.parametrize("arg,key", [
    ("foo=1", "foo"),
    ("n=1024,colour=red", "colour"),
    ("ppb=20", "ppb"),
    ("ppb=2.4", "ppb"),
    ("n=50", "n=50"),
    ("n=1024.5", "n="),
    ("ppb=nan", "ppb"),
    ("ppb=inf", "ppb"),
    ("reverse=2", "reverse"),
    ("cnr=1", "cnr"),
    ("blur=1.5", "blur"),
    ("level=1", "level"),
    ("black=0.7", "black"),
    ("exposure_us=-1", "exposure_us"),
    ("period_s=0", "period_s"),
    ("pitch_um=0.5", "pitch_um"),
    ("degree=6", "degree"),
    ("degree=20,id=1", "id"),
    ("id=2048", "id"),
    ("seed=-1", "seed"),
    ("ppb", "ppb"),
    ("start_mm=10", "start_mm"),
    ("start_mm=1000,amp_mm=990", "amp_mm"),
    ("start_mm=65500", "start_mm"),
    ("degree=7", "start_mm"),
])
def test_bad(arg, key):
    with pytest.raises(ValueError, match=key):
        simaxis.parse_spec(arg)


def test_range_edges_accepted():
    simaxis.parse_spec("n=128,ppb=12,id=2047,blur=0,cnr=5,level=0.95,black=0,exposure_us=0,"
                       "amp_mm=0")
    simaxis.parse_spec("n=4096,ppb=2.5,blur=1,exposure_us=100000,amp_mm=1,period_s=0.1")


def test_trajectory():
    p = simaxis.parse_spec("start_mm=2000,amp_mm=30,period_s=4")
    assert simaxis.true_position_mm(0, 100.0, p) == 2000.0
    # a quarter period: t = 1 s = 100 frames at 100 Hz
    assert simaxis.true_position_mm(100, 100.0, p) == pytest.approx(2030.0, abs=1e-9)
    assert simaxis.true_position_mm(300, 100.0, p) == pytest.approx(1970.0, abs=1e-9)
    assert simaxis.true_position_mm(37, 25.0, p) == pytest.approx(
        2000.0 + 30.0 * math.sin(2 * math.pi * (37 / 25.0) / 4.0))
    q = simaxis.parse_spec("pitch_um=500,start_mm=1000")
    assert simaxis.true_position_bits(0, 10.0, q) == 2000.0
    with pytest.raises(ValueError):
        simaxis.true_position_mm(0, 0.0, p)
