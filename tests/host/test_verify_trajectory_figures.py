"""plim.verify's trajectory figures and goals on readings given by hand: valid
readings after the first valid one, wrong readings, kidnap re-acquisition,
sigma calibration, jumps at faults (the tracked column of plim-detect --track
is judged by exactly this code)."""

import math

import pytest

from plim import trajectory as tj
from plim import verify as vf

PER = 65535


def labels(**on):
    d = {k: False for k in tj.LABELS}
    d.update(on)
    return d


def result(truth, cold, tracked, kidnaps=(), scenario="kidnap"):
    def col(rows, track):
        if rows is None:
            return None
        c = {"valid": [r is not None for r in rows],
             "bits": [math.nan if r is None else r[0] for r in rows],
             "status": ["ok" if r is not None else "no_tape" for r in rows]}
        if track:
            c["sigma_bits"] = [math.nan if r is None else r[1] for r in rows]
            c["jump"] = [bool(r and r[2]) for r in rows]
            c["tracking"] = [r is not None for r in rows]
        return c
    r = {"scenario": scenario, "seed": 1, "frames": len(truth), "period": PER,
         "kidnaps": list(kidnaps), "truth": truth, "cold": col(cold, False),
         "tracked": col(tracked, True)}
    return vf.score_trajectory(r)


def frames(n, acc=lambda j: [1000.0 + j], lab=lambda j: labels()):
    return [{"line": j + 2, "t_us": 1000 * (j + 1), "acceptable_bits": acc(j),
             "labels": lab(j)} for j in range(n)]


def test_valid_after_first_wrong_and_reacquisition():
    # 10 frames; frames 4, 5 lifted (no tape), a kidnap: the first frame after is 6
    acc = lambda j: [] if j in (4, 5) else [1000.0 + j]      # noqa: E731
    lab = lambda j: labels(lifted=j in (4, 5), kidnap=j == 6)  # noqa: E731
    truth = frames(10, acc, lab)
    cold = [None, None, (1002.01,), (1003.0,), None, None, None, (1007.0,), (1008.0,), (1009.0,)]
    tracked = [None, (1001.0, 0.01, False), (1002.0, 0.01, False), (1003.0, 0.01, False),
               None, None, (1003.2, 0.01, False),          # the old track held: wrong
               (1007.0, 0.01, True), (1008.0, 0.01, False), (1009.0, 0.01, False)]
    r = result(truth, cold, tracked, kidnaps=[6])
    f = vf.trajectory_figures([r])
    assert f["frames"] == 10 and f["with_tape"] == 8
    # from frame 1 (the tracked column's first) on, the 7 frames with tape in view
    assert f["counted"] == 7
    assert f["tracked"]["valid_after_first_pct"] == pytest.approx(100.0 * 7 / 7)
    assert f["cold"]["valid_after_first_pct"] == pytest.approx(100.0 * 5 / 7)
    assert f["tracked"]["wrong"] == 1 and f["cold"]["wrong"] == 0
    # cold right first at 7, tracked right first at 7: 0 frames
    assert f["reacquire_frames"] == [0] and f["reacquire_max"] == 0
    assert f["kidnap_jump_flagged"] == 1
    assert f["tracking_pct"] == pytest.approx(100.0)
    goals = vf.trajectory_goals({"kidnap": f}, f, "plim-detect --track")
    by = {(g["scope"], g["goal"]): g for g in goals}
    assert not by["kidnap", "wrong readings = 0 (tracked)"]["ok"]
    assert by["kidnap", "wrong readings = 0 (cold)"]["ok"]
    assert by["kidnap", "re-acquisition <= 2 frames"]["ok"]


@pytest.mark.parametrize("late,ok", [(0, True), (2, True), (3, False), (None, False)])
def test_reacquisition_goal(late, ok):
    n = 12
    truth = frames(n, lab=lambda j: labels(kidnap=j == 3))
    cold = [(1000.0 + j,) for j in range(n)]
    tracked = [(1000.0 + j, 0.01, False) if j < 3 or (late is not None and j >= 3 + late)
               else None for j in range(n)]
    f = vf.trajectory_figures([result(truth, cold, tracked, kidnaps=[3])])
    assert f["reacquire_frames"] == [late]
    g = [g for g in vf.trajectory_goals({"kidnap": f}, f, "") if "re-acquisition" in g["goal"]]
    assert g[0]["ok"] == ok


def test_a_kidnap_without_a_right_cold_reading_is_left_out():
    truth = frames(6, lab=lambda j: labels(kidnap=j == 2))
    f = vf.trajectory_figures([result(truth, [None] * 6, [None] * 6, kidnaps=[2])])
    assert f["reacquire_frames"] == [] and len(f["kidnap_notes"]) == 1
    g = [g for g in vf.trajectory_goals({"kidnap": f}, f, "") if "re-acquisition" in g["goal"]]
    assert not g[0]["ok"] and g[0]["note"].startswith("not measured")


@pytest.mark.parametrize("inside2,ok2", [(95, True), (93, True), (92, False), (98, False)])
def test_sigma_calibration(inside2, ok2):
    # 100 readings, sigma 0.01 bit: inside2 of them within 2 sigma, the rest at 2.5 sigma
    n = 100
    truth = frames(n)
    errs = [0.005 if j < 50 else (0.015 if j < inside2 else 0.025) for j in range(n)]
    tracked = [(1000.0 + j + e, 0.01, False) for j, e in enumerate(errs)]
    f = vf.trajectory_figures([result(truth, [None] * n, tracked, scenario="smooth")])
    s = f["sigma"]
    assert s["n"] == n
    assert s["within_1sigma_pct"] == pytest.approx(50.0)
    assert s["within_2sigma_pct"] == pytest.approx(inside2)
    assert s["within_3sigma_pct"] == pytest.approx(100.0)
    goals = {g["goal"]: g for g in vf.trajectory_goals({"smooth": f}, f, "")}
    assert goals["within 2 sigma 93..97 %"]["ok"] == ok2
    assert goals["within 3 sigma >= 99.5 %"]["ok"]


def test_readings_without_sigma_and_jumps_at_faults():
    n = 10
    truth = frames(n, lab=lambda j: labels(stall=j == 4))
    tracked = [(1000.0 + j, (math.nan if j == 0 else 0.01), j in (5, 9)) for j in range(n)]
    f = vf.trajectory_figures([result(truth, [None] * n, tracked, scenario="drops")])
    assert f["sigma"]["no_sigma"] == 1 and f["sigma"]["n"] == 9
    r = result(truth, [None] * n, tracked, scenario="drops")
    r["tracked"]["tracking"] = [j >= 6 for j in range(n)]      # the track from frame 6
    assert vf.trajectory_figures([r])["tracking_pct"] == pytest.approx(40.0)
    # frame 5 is one after the stall (within the window), frame 9 is not
    assert f["jumps"] == {"total": 2, "at_faults": 1, "elsewhere": 1}


def test_without_the_tracked_column():
    n = 5
    truth = frames(n)
    f = vf.trajectory_figures([result(truth, [(1000.0 + j,) for j in range(n)], None)])
    assert not f["tracked"]["available"] and f["tracked"]["wrong"] is None
    assert f["sigma"] is None and f["jumps"] is None and f["tracking_pct"] is None
    goals = vf.trajectory_goals({"smooth": f}, f, "no --track here")
    cold = [g for g in goals if g["goal"] == "wrong readings = 0 (cold)"]
    assert cold[0]["ok"] and cold[0]["value"] == 0
    others = [g for g in goals if g not in cold]
    assert others and all(not g["ok"] and g["note"] == "not measured: no --track here"
                          for g in others)


def test_the_re_acquisition_column():
    assert vf._reacq(0, []) == "-"
    assert vf._reacq(2, []) == "2: -"                       # not measured
    assert vf._reacq(3, [0, 2, None]) == "3: 0, 2, never"
    assert vf._reacq(9, [0] * 5 + [1, 3, None, None]) == "9: max 3, median 0, never 2"
    assert vf._reacq(7, [None] * 7) == "7: never 7"
