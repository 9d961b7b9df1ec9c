"""Verification of the C detector over the docs/conventions.md section 4 envelope.

The detector under test is the firmware code itself (build/lib/libplim.so
through plim.native.Detector, the default tape: family 16, ID 0, pitch
1 mm). The profiles come from plim.render, whose ground truth is exact.

Sets of cases (each case is rendered with its own generator,
numpy.random.default_rng([seed, SET_IDS[set], index]), so every case is
reproducible on its own with ``make_case``):

* ``position``: positions spread evenly over the whole tape (a random
  fraction of a bit added), the other parameters at NOMINAL;
* one sweep per condition of CONDITIONS (pixels per bit, blur, noise, tilt,
  distortion, contrast, dirt, motion, illumination, ink spread, bits in
  view): the condition's value at evenly spaced points over its docs/conventions.md section 4
  range, several cases per point, the other parameters at NOMINAL (position
  and direction drawn per case);
* ``envelope``: scenes drawn over the whole envelope (plim.render.sample_scene);
* ``map``: a grid over (pixels per bit, contrast-to-noise), the other
  parameters drawn over the envelope; its availability is the map.

Error = detected minus true position in bits, wrapped to (-period/2,
period/2]. A *wrong reading* is a valid reading with |error| > 0.5 bit; RMS,
p99 and max are over the valid readings that are not wrong.

Goals (the detector's, docs/detector.md): no wrong reading, availability >= 99 %, RMS <=
0.01 bit, p99 <= 0.04 bit; checked on all cases together ("all") and on the
envelope set alone ("envelope"); for --images, on the images.

``verify_images`` reads frames (PGM/PNG) that come with a JSON sidecar of
known position, reads them with the firmware's frame stage (libplim.so, as
plim-detect --frame) and checks them the same way.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import json
import math
import os
import platform
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence as Seq, TextIO, Tuple

import numpy as np

from . import render
from .errors import UsageError

DEGREE = 16
IDENT = 0
POLY = 0x1002D
PITCH_UM = 1000
PERIOD = (1 << DEGREE) - 1
WRONG_BITS = 0.5

GOALS = {"wrong": 0, "valid_pct": 99.0, "rms_bits": 0.01, "p99_bits": 0.04}

#: the other parameters of a condition sweep (moderate, inside the envelope)
NOMINAL = dict(n=1024, ppb=6.0, blur_px=0.6, motion_bits=0.1, level=0.5, gradient=0.1,
               vignetting=-0.05, black=0.15, spread_bits=0.05, cnr=100.0, tilt=0.0,
               distortion=0.0, depth=12, rows=8, dirt=())


class VerifyError(UsageError):
    """A bad option or input of ``plim verify``: one line, exit status 2."""


# --------------------------------------------------------------------------
# Conditions and cases


def _set(field):
    def f(kw, x, rng):
        kw[field] = float(x)
    return f


def _ppb(kw, x, rng):
    kw["ppb"] = float(x)
    kw["blur_px"] = min(kw["blur_px"], 0.35 * x)


def _blur(kw, x, rng):
    top = min(12.0, 1.5 / x) if x > 0 else 12.0
    ppb = float(rng.uniform(2.5, top))
    kw["ppb"] = ppb
    kw["blur_px"] = float(x) * ppb


def _illumination(kw, x, rng):
    kw["level"] = float(x)
    kw["gradient"] = float(rng.uniform(-0.25, 0.25))
    kw["vignetting"] = float(rng.uniform(-0.15, 0.0))


def _dirt(kw, x, rng):
    view = kw["n"] / kw["ppb"]
    total = min(float(x), 0.15 * view)
    if total <= 1e-6:
        kw["dirt"] = ()
        return
    w1 = min(3.0, total * float(rng.uniform(0.25, 0.75)))
    w2 = total - w1
    if w2 > 3.0:
        w2, w1 = 3.0, total - 3.0
    blobs = []
    for w in (w1, w2):
        if w < 1e-3:
            continue
        c = float(rng.uniform(-0.45, 0.45)) * view
        v = float(rng.uniform(0.0, 0.3)) if rng.random() < 0.5 else float(rng.uniform(0.9, 1.1))
        blobs.append((c, float(w), v))
    kw["dirt"] = tuple(blobs)


def _view(kw, x, rng):
    kw["ppb"] = 4.0
    kw["n"] = int(round(float(x) * 4.0))


@dataclass(frozen=True)
class Condition:
    name: str
    label: str
    lo: float
    hi: float
    apply: Callable
    log: bool = False


CONDITIONS: List[Condition] = [
    Condition("ppb", "pixels per bit", 2.5, 12.0, _ppb),
    Condition("blur", "optical blur sigma, bits (ppb drawn so that sigma <= 1.5 px)",
              0.0, 0.35, _blur),
    Condition("noise", "contrast-to-noise ratio", 10.0, 1000.0, _set("cnr"), log=True),
    Condition("tilt", "tilt: scale change at the ends", -0.02, 0.02, _set("tilt")),
    Condition("distortion", "radial lens distortion at the ends", -0.02, 0.02,
              _set("distortion")),
    Condition("contrast", "black reflectance, relative to white", 0.0, 0.4, _set("black")),
    Condition("dirt", "dirt: total width of two blobs, bits", 0.0, 6.0, _dirt),
    Condition("motion", "motion blur, bits", 0.0, 0.5, _set("motion_bits")),
    Condition("illumination", "illumination level (gradient and vignetting drawn)",
              0.1, 0.9, _illumination),
    Condition("spread", "ink spread on each edge, bits", -0.15, 0.15, _set("spread_bits")),
    Condition("view", "bits in view (ppb 4)", 32.0, 256.0, _view, log=True),
]
COND = {c.name: c for c in CONDITIONS}

#: set name -> the second word of every case's seed (stable: append only)
SET_IDS = {"position": 0, "envelope": 1, "map": 2}
for _k, _c in enumerate(CONDITIONS):
    SET_IDS[_c.name] = 10 + _k


@dataclass(frozen=True)
class Plan:
    position: int = 1000           # cases over the whole tape
    points: int = 13               # points per condition sweep
    per_point: int = 60            # cases per point
    envelope: int = 16000          # random envelope cases
    map_ppb: int = 8
    map_cnr: int = 6
    per_cell: int = 32


PLANS = {"default": Plan(), "quick": Plan(position=200, points=7, per_point=20, envelope=1500,
                                          map_ppb=5, map_cnr=4, per_cell=10)}


def scaled(plan: Plan, scale: float) -> Plan:
    def s(v, lo=1):
        return max(lo, int(round(v * scale)))
    return dataclasses.replace(plan, position=s(plan.position, 2), per_point=s(plan.per_point),
                               envelope=s(plan.envelope), per_cell=s(plan.per_cell))


@dataclass(frozen=True)
class CaseSpec:
    set: str
    index: int
    x: float = float("nan")        # the condition's value (position set: bits)
    y: float = float("nan")        # map: contrast-to-noise (x: ppb)


def points_of(cond: Condition, count: int) -> np.ndarray:
    if count == 1:
        return np.array([0.5 * (cond.lo + cond.hi)])
    if cond.log:
        return np.exp(np.linspace(math.log(cond.lo), math.log(cond.hi), count))
    return np.linspace(cond.lo, cond.hi, count)


def map_axes(plan: Plan) -> Tuple[np.ndarray, np.ndarray]:
    ppb = np.linspace(2.5, 12.0, plan.map_ppb)
    cnr = np.exp(np.linspace(math.log(10.0), math.log(1000.0), plan.map_cnr))
    return ppb, cnr


def build_cases(plan: Plan) -> List[CaseSpec]:
    """Every case of a plan, in a fixed order."""
    cases: List[CaseSpec] = []
    view = NOMINAL["n"] / NOMINAL["ppb"]
    half = 0.55 * view + 2.0
    pos = np.linspace(half, PERIOD - half - 1.0, plan.position)
    cases += [CaseSpec("position", i, float(x)) for i, x in enumerate(pos)]
    for c in CONDITIONS:
        pts = points_of(c, plan.points)
        k = 0
        for x in pts:
            for _ in range(plan.per_point):
                cases.append(CaseSpec(c.name, k, float(x)))
                k += 1
    cases += [CaseSpec("envelope", i) for i in range(plan.envelope)]
    ppbs, cnrs = map_axes(plan)
    k = 0
    for p in ppbs:
        for q in cnrs:
            for _ in range(plan.per_cell):
                cases.append(CaseSpec("map", k, float(p), float(q)))
                k += 1
    return cases


def make_scene(seed: int, spec: CaseSpec) -> Tuple[render.Scene, np.random.Generator]:
    """The scene of one case and the generator that then renders its noise."""
    rng = np.random.default_rng([int(seed), SET_IDS[spec.set], int(spec.index)])
    if spec.set == "envelope":
        return render.sample_scene(rng), rng
    if spec.set == "map":
        ppb = spec.x
        lo = max(128.0, 32.0 * ppb)
        n = min(4096, int(math.floor(math.exp(rng.uniform(math.log(lo), math.log(4097))))))
        return render.sample_scene(rng, n=n, ppb=ppb, cnr=spec.y), rng
    kw = dict(NOMINAL)
    if spec.set != "position":
        COND[spec.set].apply(kw, spec.x, rng)
    view = kw["n"] / kw["ppb"]
    half = 0.55 * view + 2.0
    if spec.set == "position":
        kw["position_bits"] = float(spec.x) + float(rng.uniform(0.0, 1.0))
    else:
        kw["position_bits"] = float(rng.uniform(half, PERIOD - half))
    kw["reverse"] = bool(rng.random() < 0.5)
    return render.Scene(**kw), rng


def make_case(seed: int, spec: CaseSpec) -> Tuple[render.Scene, np.ndarray]:
    """(scene, profile) of one case, exactly as verify renders it."""
    scene, rng = make_scene(seed, spec)
    return scene, render.render_profile(scene, rng)


def wrap_error(detected: float, truth: float, period: int = PERIOD) -> float:
    """detected - truth in bits, wrapped into (-period/2, period/2]."""
    e = (float(detected) - float(truth)) % period
    return e - period if e > period / 2.0 else e


# --------------------------------------------------------------------------
# Running the detector (optionally in worker processes)

_DET = None


def _detector(lib_path: Optional[str]):
    global _DET
    if _DET is None:
        from . import native
        _DET = native.Detector(native.Library(lib_path), degree=DEGREE, ident=IDENT,
                               pitch_um=PITCH_UM)
    return _DET


def run_case(det, seed: int, spec: CaseSpec) -> tuple:
    """(valid, status, error bits or nan, direction right, detected ppb)."""
    scene, prof = make_case(seed, spec)
    r = det.run(prof)
    valid = bool(r["valid"])
    err = wrap_error(r["position_bits"], scene.position_bits) if valid else float("nan")
    right = (r["direction"] == ("reverse" if scene.reverse else "forward")) if valid else True
    return valid, r["status"], err, bool(right), float(r["ppb"])


def _run_chunk(job):
    seed, lib_path, specs = job
    det = _detector(lib_path)
    return [run_case(det, seed, s) for s in specs]


class Progress:
    """A progress bar on stderr (tqdm when installed)."""

    def __init__(self, total: int, label: str = "verify", stream: Optional[TextIO] = None,
                 enabled: bool = True):
        self.total = max(int(total), 1)
        self.done = 0
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._step = -1
        self._tqdm = None
        if enabled:
            try:
                from tqdm import tqdm  # type: ignore
                self._tqdm = tqdm(total=total, desc=label, unit="case", file=self.stream,
                                  leave=True)
            except Exception:  # noqa: BLE001  (no tqdm: the simple bar)
                self._tqdm = None
        try:
            self._tty = self.stream.isatty()
        except (AttributeError, ValueError):
            self._tty = False

    def update(self, k: int) -> None:
        self.done += k
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.update(k)
            return
        now = time.perf_counter()
        frac = min(1.0, self.done / self.total)
        if self._tty:
            if now - self._last < 0.1 and self.done < self.total:
                return
            self._last = now
            w = 30
            bar = "#" * int(round(frac * w))
            self.stream.write(f"\r{self.label}: [{bar:<{w}}] {self.done}/{self.total} "
                              f"{100 * frac:3.0f} % {now - self.t0:5.1f} s")
            self.stream.flush()
        else:
            step = int(frac * 10)
            if step != self._step:
                self._step = step
                self.stream.write(f"{self.label}: {self.done}/{self.total} ({100 * frac:.0f} %, "
                                  f"{now - self.t0:.1f} s)\n")
                self.stream.flush()

    def close(self) -> None:
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.close()
        elif self._tty:
            self.stream.write("\n")
            self.stream.flush()


def run_cases(seed: int, cases: Seq[CaseSpec], jobs: int = 1, lib_path: Optional[str] = None,
              progress: Optional[Progress] = None, chunk: int = 64) -> List[tuple]:
    """run_case over all cases (in order), in ``jobs`` processes."""
    chunks = [list(cases[i:i + chunk]) for i in range(0, len(cases), chunk)]
    out: List[tuple] = []
    if jobs <= 1 or len(chunks) <= 1:
        det = _detector(lib_path)
        for c in chunks:
            out += [run_case(det, seed, s) for s in c]
            if progress:
                progress.update(len(c))
        return out
    import multiprocessing as mp
    try:
        ctx = mp.get_context("fork")
    except ValueError:
        ctx = mp.get_context()
    # Ctrl-C reaches every process of the terminal's group: the workers
    # ignore it (from the fork on) and the parent alone stops, ending the
    # pool (terminate() on leaving the with block) and reporting once.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    finally:
        signal.signal(signal.SIGINT, previous)
    with pool:
        for c, res in zip(chunks, pool.imap(_run_chunk, [(seed, lib_path, c) for c in chunks])):
            out += res
            if progress:
                progress.update(len(c))
    return out


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


# --------------------------------------------------------------------------
# Figures


def summary(valid: np.ndarray, err: np.ndarray, right: Optional[np.ndarray] = None) -> dict:
    valid = np.asarray(valid, dtype=bool)
    err = np.asarray(err, dtype=np.float64)
    n = int(valid.size)
    nv = int(valid.sum())
    aerr = np.where(valid, np.abs(np.nan_to_num(err, nan=0.0)), 0.0)
    wrong = valid & (aerr > WRONG_BITS)
    good = valid & ~wrong
    g = aerr[good]
    out = {
        "cases": n,
        "valid": nv,
        "valid_pct": 100.0 * nv / n if n else None,
        "wrong": int(wrong.sum()),
        "good": int(good.sum()),
        "rms_bits": float(np.sqrt(np.mean(g * g))) if g.size else None,
        "p99_bits": float(np.percentile(g, 99)) if g.size else None,
        "max_bits": float(g.max()) if g.size else None,
        "bias_bits": float(np.mean(err[good])) if g.size else None,
    }
    if right is not None:
        out["wrong_direction"] = int((valid & ~np.asarray(right, dtype=bool)).sum())
    return out


def check_goals(s: dict, scope: str) -> List[dict]:
    def row(goal, target, value, ok):
        return {"scope": scope, "goal": goal, "target": target, "value": value, "ok": bool(ok)}
    out = [row("wrong readings = 0", GOALS["wrong"], s["wrong"], s["wrong"] <= GOALS["wrong"])]
    v = s["valid_pct"]
    out.append(row("valid >= 99 %", GOALS["valid_pct"], v,
                   v is not None and v >= GOALS["valid_pct"]))
    v = s["rms_bits"]
    out.append(row("RMS <= 0.01 bit", GOALS["rms_bits"], v, v is not None and v <= GOALS["rms_bits"]))
    v = s["p99_bits"]
    out.append(row("p99 <= 0.04 bit", GOALS["p99_bits"], v, v is not None and v <= GOALS["p99_bits"]))
    return out


def status_counts(valid, status) -> Dict[str, int]:
    counts: Dict[str, int] = {}
    for v, s in zip(valid, status):
        if not v:
            counts[s] = counts.get(s, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


# --------------------------------------------------------------------------
# Plots (matplotlib, Agg)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_position(path: Path, x, valid, err, title="error against position") -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    x = np.asarray(x)
    v = np.asarray(valid, dtype=bool)
    e = np.asarray(err)
    ax.plot(x[v], e[v], ".", ms=3, color="tab:blue", label="valid")
    if (~v).any():
        ax.plot(x[~v], np.zeros((~v).sum()), "x", ms=5, color="tab:red", label="not valid")
    lim = GOALS["p99_bits"]
    ax.axhline(lim, color="0.6", lw=0.8, ls="--")
    ax.axhline(-lim, color="0.6", lw=0.8, ls="--", label="p99 goal")
    if v.any():
        top = max(2 * lim, float(np.nanmax(np.abs(e[v]))) * 1.1)
        ax.set_ylim(-top, top)
    ax.set_xlabel("true position, bits")
    ax.set_ylabel("error, bits")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_condition(path: Path, cond: Condition, xs, valid, err, points: List[dict]) -> None:
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    xs = np.asarray(xs)
    v = np.asarray(valid, dtype=bool)
    floor = 1e-5
    e = np.maximum(np.abs(np.asarray(err)), floor)
    a1.plot(xs[v], e[v], ".", ms=2.5, color="tab:blue", alpha=0.5, label="|error|")
    px = [p["x"] for p in points]
    a1.plot(px, [np.nan if p["rms_bits"] is None else p["rms_bits"] for p in points], "-o",
            ms=3, color="tab:green", label="RMS")
    a1.plot(px, [np.nan if p["p99_bits"] is None else p["p99_bits"] for p in points], "-s",
            ms=3, color="tab:orange", label="p99")
    a1.axhline(GOALS["rms_bits"], color="tab:green", lw=0.8, ls="--")
    a1.axhline(GOALS["p99_bits"], color="tab:orange", lw=0.8, ls="--")
    a1.set_ylabel("|error|, bits")
    a1.set_yscale("log")
    a1.set_ylim(floor, max(0.1, float(np.nanmax(e[v])) * 1.5) if v.any() else 0.1)
    a1.legend(fontsize=8, loc="upper left")
    a1.set_title(cond.label)
    a2.plot(px, [p["valid_pct"] for p in points], "-o", ms=3, color="tab:purple")
    a2.axhline(GOALS["valid_pct"], color="0.5", lw=0.8, ls="--")
    a2.set_ylabel("valid, %")
    a2.set_ylim(min(90.0, min(p["valid_pct"] for p in points) - 2), 100.5)
    a2.set_xlabel(cond.label)
    if cond.log:
        a2.set_xscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_map(path: Path, ppbs, cnrs, grid) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    g = np.asarray(grid, dtype=np.float64)
    im = ax.imshow(g.T, origin="lower", aspect="auto", cmap="viridis", vmin=min(80.0, g.min()),
                   vmax=100.0)
    for i in range(g.shape[0]):
        for j in range(g.shape[1]):
            ax.text(i, j, f"{g[i, j]:.0f}", ha="center", va="center", fontsize=7,
                    color="w" if g[i, j] < 95 else "k")
    ax.set_xticks(range(len(ppbs)), [f"{p:.1f}" for p in ppbs])
    ax.set_yticks(range(len(cnrs)), [f"{c:.0f}" for c in cnrs])
    ax.set_xlabel("pixels per bit")
    ax.set_ylabel("contrast-to-noise")
    ax.set_title("availability, % (other parameters over the envelope)")
    fig.colorbar(im, ax=ax, label="valid, %")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_hist(path: Path, valid, err, title) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    v = np.asarray(valid, dtype=bool)
    e = np.asarray(err)[v]
    e = e[np.abs(e) <= WRONG_BITS]
    if e.size:
        top = max(0.05, float(np.abs(e).max()))
        ax.hist(e, bins=np.linspace(-top, top, 81), color="tab:blue")
        ax.set_yscale("log")
    ax.set_xlabel("error, bits (valid readings, wrong ones left out)")
    ax.set_ylabel("cases")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --------------------------------------------------------------------------
# Report (Markdown or HTML from one list of blocks)


def fmt(v, nd=4, pct=False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if pct:
        return f"{v:.2f} %"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{v:.{nd}f}"


def nice(x: float) -> str:
    if x == 0:
        return "0"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.3g}"


def render_blocks(blocks: list, kind: str) -> str:
    if kind == "md":
        L = []
        for b in blocks:
            if b[0] == "h":
                L += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                L += [b[1], ""]
            elif b[0] == "pre":
                L += ["```", b[1], "```", ""]
            elif b[0] == "img":
                L += [f"![{b[2]}]({b[1]})", ""]
            elif b[0] == "table":
                hdr, rows = b[1], b[2]
                L.append("| " + " | ".join(hdr) + " |")
                L.append("|" + "|".join("---" if i == 0 else "---:" for i in range(len(hdr))) + "|")
                for r in rows:
                    L.append("| " + " | ".join(str(c) for c in r) + " |")
                L.append("")
        return "\n".join(L)
    e = html.escape
    L = ["<!DOCTYPE html>", "<html><head><meta charset='utf-8'><title>plim verify</title>",
         "<style>body{font-family:sans-serif;max-width:60em;margin:1em auto}"
         "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;"
         "text-align:right}td:first-child,th:first-child{text-align:left}"
         "img{max-width:100%}</style></head><body>"]
    for b in blocks:
        if b[0] == "h":
            L.append(f"<h{b[1]}>{e(b[2])}</h{b[1]}>")
        elif b[0] == "p":
            L.append(f"<p>{e(b[1])}</p>")
        elif b[0] == "pre":
            L.append(f"<pre>{e(b[1])}</pre>")
        elif b[0] == "img":
            L.append(f"<p><img src='{e(b[1])}' alt='{e(b[2])}'></p>")
        elif b[0] == "table":
            L.append("<table><tr>" + "".join(f"<th>{e(str(h))}</th>" for h in b[1]) + "</tr>")
            for r in b[2]:
                L.append("<tr>" + "".join(f"<td>{e(str(c))}</td>" for c in r) + "</tr>")
            L.append("</table>")
    L.append("</body></html>")
    return "\n".join(L)


SUMMARY_HEADER = ["set", "cases", "valid", "wrong", "RMS, bits", "p99, bits", "max, bits",
                  "bias, bits"]


def summary_row(name, s) -> list:
    return [name, s["cases"], fmt(s["valid_pct"], pct=True), s["wrong"], fmt(s["rms_bits"]),
            fmt(s["p99_bits"]), fmt(s["max_bits"]), fmt(s["bias_bits"])]


def goal_rows(goals) -> list:
    return [[g["scope"], g["goal"], fmt(g["value"], pct=g["goal"].startswith("valid")),
             "ok" if g["ok"] else "**FAILED**"] for g in goals]


def git_state() -> str:
    try:
        root = Path(__file__).resolve().parents[2]
        return subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty"],
                              capture_output=True, text=True, timeout=10).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def file_id(path) -> str:
    import hashlib
    try:
        data = Path(path).read_bytes()
        return f"sha256 {hashlib.sha256(data).hexdigest()[:12]}"
    except OSError:
        return "missing"


# --------------------------------------------------------------------------
# The sweeps


def verify_sweeps(out_dir: Path, seed: int = 1, quick: bool = False, scale: float = 1.0,
                  jobs: int = 1, fmt_kind: str = "md", lib_path: Optional[str] = None,
                  progress: bool = True, command: str = "plim verify") -> dict:
    """Run every set, write the report, plots and summary.json; the summary."""
    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    plan = PLANS["quick" if quick else "default"]
    if scale != 1.0:
        plan = scaled(plan, scale)
    cases = build_cases(plan)
    lib_path = _lib_path(lib_path)
    bar = Progress(len(cases), "plim verify", enabled=progress)
    try:
        res = run_cases(seed, cases, jobs=jobs, lib_path=lib_path, progress=bar)
    finally:
        bar.close()
    t_run = time.perf_counter() - t0

    sets: Dict[str, dict] = {}
    for spec, r in zip(cases, res):
        d = sets.setdefault(spec.set, {"x": [], "y": [], "valid": [], "status": [], "err": [],
                                       "right": [], "ppb": [], "index": []})
        d["index"].append(spec.index)
        d["x"].append(spec.x)
        d["y"].append(spec.y)
        d["valid"].append(r[0])
        d["status"].append(r[1])
        d["err"].append(r[2])
        d["right"].append(r[3])
        d["ppb"].append(r[4])
    arr = {k: {f: np.asarray(v) for f, v in d.items()} for k, d in sets.items()}

    set_summ = {k: summary(a["valid"], a["err"], a["right"]) for k, a in arr.items()}
    allv = np.concatenate([a["valid"] for a in arr.values()])
    alle = np.concatenate([a["err"] for a in arr.values()])
    allr = np.concatenate([a["right"] for a in arr.values()])
    overall = summary(allv, alle, allr)
    goals = check_goals(overall, "all") + check_goals(set_summ["envelope"], "envelope")

    cond_out = {}
    for c in CONDITIONS:
        a = arr[c.name]
        pts = []
        for x in points_of(c, plan.points):
            sel = a["x"] == float(x)
            s = summary(a["valid"][sel], a["err"][sel], a["right"][sel])
            s["x"] = float(x)
            pts.append(s)
        cond_out[c.name] = {"label": c.label, "lo": c.lo, "hi": c.hi, "log": c.log,
                            "points": pts}
    ppbs, cnrs = map_axes(plan)
    m = arr["map"]
    grid = np.zeros((len(ppbs), len(cnrs)))
    for i, p in enumerate(ppbs):
        for j, q in enumerate(cnrs):
            sel = (m["x"] == float(p)) & (m["y"] == float(q))
            grid[i, j] = 100.0 * m["valid"][sel].mean()

    # plots
    plots = {}
    plot_position(out_dir / "error_vs_position.png", arr["position"]["x"],
                  arr["position"]["valid"], arr["position"]["err"],
                  "error against position over the whole tape (nominal conditions)")
    plots["position"] = "error_vs_position.png"
    for c in CONDITIONS:
        name = f"cond_{c.name}.png"
        a = arr[c.name]
        plot_condition(out_dir / name, c, a["x"], a["valid"], a["err"], cond_out[c.name]["points"])
        plots[c.name] = name
    plot_map(out_dir / "availability_map.png", ppbs, cnrs, grid)
    plots["map"] = "availability_map.png"
    plot_hist(out_dir / "error_hist.png", arr["envelope"]["valid"], arr["envelope"]["err"],
              "error over the envelope (random scenes)")
    plots["envelope"] = "error_hist.png"

    # worst cases
    worst = []
    for k, a in arr.items():
        ae = np.where(a["valid"], np.abs(np.nan_to_num(a["err"], nan=0.0)), -1.0)
        for i in np.argsort(-ae)[:5]:
            if ae[i] < 0:
                break
            worst.append({"set": k, "index": int(a["index"][i]), "x": _num(a["x"][i]),
                          "y": _num(a["y"][i]), "error_bits": float(a["err"][i])})
    worst.sort(key=lambda w: -abs(w["error_bits"]))
    worst = worst[:12]
    for w in worst:
        sc, _ = make_scene(seed, CaseSpec(w["set"], w["index"], _nan(w["x"]), _nan(w["y"])))
        w["scene"] = scene_brief(sc)

    wall = time.perf_counter() - t0
    summ = {
        "command": command,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git": git_state(),
        "host": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "lib": lib_path or "default",
        "lib_id": file_id(lib_path) if lib_path else None,
        "tape": {"degree": DEGREE, "id": IDENT, "poly": f"0x{POLY:X}", "pitch_um": PITCH_UM},
        "seed": seed,
        "quick": bool(quick),
        "scale": scale,
        "jobs": jobs,
        "plan": dataclasses.asdict(plan),
        "nominal": {k: (list(v) if isinstance(v, tuple) else v) for k, v in NOMINAL.items()},
        "cases": len(cases),
        "run_s": t_run,
        "wall_s": wall,
        "goals_target": GOALS,
        "goals": goals,
        "ok": all(g["ok"] for g in goals),
        "overall": overall,
        "sets": set_summ,
        "conditions": cond_out,
        "map": {"ppb": [float(p) for p in ppbs], "cnr": [float(q) for q in cnrs],
                "valid_pct": grid.tolist()},
        "invalid_statuses": {k: status_counts(a["valid"], a["status"]) for k, a in arr.items()},
        "worst": worst,
        "plots": plots,
        "reproduce": "from plim import verify; scene, profile = verify.make_case(seed, "
                     "verify.CaseSpec(set, index, x, y)) (x, y from cases.json; null = nan)",
        "cases_file": "cases.json",
    }
    per_case = {
        "seed": seed,
        "per_case": {k: {"index": a["index"].tolist(), "x": [_num(v) for v in a["x"]],
                         "y": [_num(v) for v in a["y"]], "valid": a["valid"].tolist(),
                         "status": a["status"].tolist(),
                         "error_bits": [None if not vv else round(float(e), 6)
                                        for vv, e in zip(a["valid"], a["err"])]}
                     for k, a in arr.items()},
    }
    with open(out_dir / "cases.json", "w") as f:
        json.dump(per_case, f, separators=(",", ":"))
        f.write("\n")
    _write_sweep_report(out_dir, summ, fmt_kind)
    return summ


def _num(v):
    v = float(v)
    return None if math.isnan(v) else v


def _opt(v, nd):
    return f"{float(v):.{nd}f}" if isinstance(v, (int, float)) else "-"


def _nan(v):
    return float("nan") if v is None else float(v)


def scene_brief(s: render.Scene) -> str:
    return (f"n={s.n} ppb={s.ppb:.2f} pos={s.position_bits:.2f} blur={s.blur_px / s.ppb:.2f}b "
            f"motion={s.motion_bits:.2f} cnr={s.cnr:.0f} black={s.black:.2f} "
            f"tilt={s.tilt:+.3f} dist={s.distortion:+.3f} dirt={len(s.dirt)} "
            f"depth={s.depth}x{s.rows} {'rev' if s.reverse else 'fwd'}")


def _header_blocks(summ: dict, title: str) -> list:
    return [("h", 1, title),
            ("p", f"Command: `{summ['command']}`; {summ['date']}; git {summ['git']}; "
                  f"library {summ['lib']}; {summ['host']}; "
                  f"{summ['cases']} cases in {summ['wall_s']:.1f} s."),
            ("h", 2, "Goals"),
            ("p", "PASS: every goal holds." if summ["ok"] else "FAIL: some goals do not hold."),
            ("table", ["scope", "goal", "measured", ""], goal_rows(summ["goals"]))]


def _write_sweep_report(out_dir: Path, summ: dict, kind: str) -> None:
    B = _header_blocks(summ, "plim verify: the C detector over the envelope")
    B.append(("p", "Error = detected minus true position (bits). A wrong reading is a valid "
                   "one off by more than 0.5 bit; RMS, p99, max and bias are over the other "
                   "valid readings. Condition sweeps keep the other parameters at "
                   "nominal values: " + ", ".join(f"{k}={v}" for k, v in summ["nominal"].items())
                   + "; position and direction drawn per case."))
    B.append(("h", 2, "Sets"))
    rows = [summary_row("all", summ["overall"])]
    rows += [summary_row(k, s) for k, s in summ["sets"].items()]
    B.append(("table", SUMMARY_HEADER, rows))
    B.append(("h", 2, "Error against position"))
    B.append(("img", summ["plots"]["position"], "error against position"))
    B.append(("h", 2, "Conditions"))
    for name, c in summ["conditions"].items():
        B.append(("h", 3, f"{name}: {c['label']}"))
        B.append(("img", summ["plots"][name], name))
        B.append(("table", ["value", "cases", "valid", "wrong", "RMS, bits", "p99, bits",
                            "max, bits"],
                  [[nice(p["x"]), p["cases"], fmt(p["valid_pct"], pct=True), p["wrong"],
                    fmt(p["rms_bits"]), fmt(p["p99_bits"]), fmt(p["max_bits"])]
                   for p in c["points"]]))
    B.append(("h", 2, "Availability over (pixels per bit, contrast-to-noise)"))
    B.append(("img", summ["plots"]["map"], "availability map"))
    mp = summ["map"]
    B.append(("table", ["ppb \\ CNR"] + [f"{q:.0f}" for q in mp["cnr"]],
              [[f"{p:.2f}"] + [f"{v:.1f}" for v in row] for p, row in zip(mp["ppb"],
                                                                          mp["valid_pct"])]))
    B.append(("h", 2, "Whole envelope"))
    B.append(("img", summ["plots"]["envelope"], "error histogram"))
    B.append(("h", 2, "Invalid readings by status"))
    B.append(("table", ["set", "statuses"],
              [[k, ", ".join(f"{s} {n}" for s, n in v.items()) or "-"]
               for k, v in summ["invalid_statuses"].items()]))
    B.append(("h", 2, "Largest errors"))
    B.append(("table", ["set", "index", "x", "error, bits", "scene"],
              [[w["set"], w["index"], "-" if w["x"] is None else nice(w["x"]),
                f"{w['error_bits']:+.4f}", w["scene"]] for w in summ["worst"]]))
    B.append(("p", "Reproduce a case: " + summ["reproduce"]))
    _write(out_dir, summ, B, kind)


def _write(out_dir: Path, summ: dict, blocks: list, kind: str) -> None:
    name = "report.html" if kind == "html" else "report.md"
    (out_dir / name).write_text(render_blocks(blocks, kind) + "\n")
    summ["report"] = str(out_dir / name)
    with open(out_dir / "summary.json", "w") as f:
        json.dump(summ, f, indent=1, default=float)
        f.write("\n")


def _lib_path(lib_path: Optional[str]) -> str:
    """The detector library (native.library_path), loaded once here so that a
    missing one is a LibraryError before any work."""
    from . import native
    native.load(lib_path)
    return native.library_path(lib_path)[0]


# --------------------------------------------------------------------------
# Images with known positions

IMAGE_EXTS = (".pgm", ".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")


def find_images(d: Path) -> List[Tuple[Path, Optional[Path]]]:
    out = []
    for p in sorted(d.iterdir()):
        if p.is_file() and p.suffix.lower() in IMAGE_EXTS:
            side = p.with_suffix(".json")
            out.append((p, side if side.is_file() else None))
    return out


def read_sidecar(side: Path) -> Tuple[dict, tuple]:
    """(the sidecar's JSON object, (degree, ID or None, polynomial or None,
    pitch in um)) of a frame's JSON sidecar: position_mm (a number) and
    optionally degree, id or poly, pitch_mm or pitch_um (the pitch rules of
    plim.manifest: whole um, both given must agree; default 1000 um) and
    band_rows [lo, hi]. VerifyError naming the file and the field."""
    from . import manifest as mf
    from . import sequence as sq

    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise VerifyError(f"{side}: cannot read the sidecar: {e}") from None
    if not isinstance(meta, dict) or not mf._is_num(meta.get("position_mm")):
        raise VerifyError(f"{side}: the sidecar has no numeric position_mm")
    try:
        pitch_um = mf.pitch_um_of(meta, str(side), default=PITCH_UM)
    except mf.ManifestError as e:
        raise VerifyError(str(e)) from None
    degree = meta.get("degree", DEGREE)
    if not mf._is_int(degree) or not sq.MIN_DEGREE <= degree <= sq.MAX_DEGREE:
        raise VerifyError(f"{side}: degree must be an integer {sq.MIN_DEGREE}..{sq.MAX_DEGREE} "
                          f"(got {json.dumps(degree)})")
    ident, poly = meta.get("id"), meta.get("poly")
    try:
        if ident is not None:
            if not mf._is_int(ident):
                raise ValueError
            poly = None
        elif poly is not None:
            poly = int(poly, 0) if isinstance(poly, str) else poly
            if not mf._is_int(poly):
                raise ValueError
        else:
            ident = IDENT
    except (TypeError, ValueError):
        raise VerifyError(f"{side}: id must be an integer and poly an integer or "
                          "a hexadecimal string") from None
    band = meta.get("band_rows")
    if band is not None and not (isinstance(band, list) and len(band) == 2
                                 and all(mf._is_int(b) for b in band)):
        raise VerifyError(f"{side}: band_rows must be [lo, hi], two integers "
                          f"(got {json.dumps(band)})")
    return meta, (int(degree), ident, poly, pitch_um)


def verify_images(img_dir: Path, out_dir: Path, fmt_kind: str = "md",
                  lib_path: Optional[str] = None, progress: bool = True,
                  command: str = "plim verify --images") -> dict:
    from . import frames, native
    t0 = time.perf_counter()
    if not img_dir.is_dir():
        raise VerifyError(f"--images {img_dir}: not a directory")
    found = find_images(img_dir)
    usable = [(p, s) for p, s in found if s is not None]
    skipped = [p.name for p, s in found if s is None]
    if not usable:
        raise VerifyError(f"--images {img_dir}: no frame (PGM/PNG) with a JSON sidecar "
                          f"holding position_mm")
    sidecars = [read_sidecar(side) for _p, side in usable]   # all checked before any work
    lib_path = _lib_path(lib_path)
    lib = native.Library(lib_path)
    dets = {}
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    bar = Progress(len(usable), "plim verify --images", enabled=progress)
    try:
        for (p, side), (meta, key) in zip(usable, sidecars):
            degree, ident, poly, pitch_um = key
            pitch_mm = pitch_um / 1000.0
            if key not in dets:
                try:
                    dets[key] = native.Detector(lib, degree=degree, ident=ident, poly=poly,
                                                pitch_um=pitch_um)
                except Exception as e:  # noqa: BLE001
                    raise VerifyError(f"{side}: cannot set up the detector: {e}") from None
            det = dets[key]
            try:
                frame, maxval = frames.read_frame(p)
            except (OSError, ValueError) as e:
                raise VerifyError(f"{p}: {e}") from None
            band = meta.get("band_rows")
            rws = (band[0], band[1]) if band else None
            if rws is None:  # the firmware's own frame stage
                r = det.run_frame(frame)
            else:            # rows named by the sidecar: a plain band sum over them
                r = det.run(frames.profile_from_frame(frame, rws, maxval))
            period = (1 << degree) - 1
            truth_bits = float(meta["position_mm"]) / pitch_mm
            valid = bool(r["valid"])
            err = wrap_error(r["position_bits"], truth_bits, period) if valid else float("nan")
            right = True
            if valid and meta.get("direction") in ("forward", "reverse"):
                right = r["direction"] == meta["direction"]
            rows.append({"file": p.name, "position_mm": float(meta["position_mm"]),
                         "valid": valid, "status": r["status"],
                         "read_mm": r["position_bits"] * pitch_mm if valid else None,
                         "error_bits": None if not valid else float(err),
                         "ppb": r["ppb"], "direction": r["direction"],
                         "direction_right": bool(right), "quality": r["quality"],
                         "bits": r["bits"], "errors": r["errors"],
                         "rows": list(rws) if rws is not None else None,
                         "band_rows": r.get("band_rows"),
                         "read_angle_deg": r.get("angle_deg"),
                         "read_lateral_px": r.get("lateral_px"),
                         "true_ppb": meta.get("ppb"), "angle_deg": meta.get("angle_deg"),
                         "lateral_px": meta.get("lateral_px")})
            bar.update(1)
    finally:
        bar.close()
    valid = np.array([r["valid"] for r in rows])
    err = np.array([np.nan if r["error_bits"] is None else r["error_bits"] for r in rows])
    right = np.array([r["direction_right"] for r in rows])
    s = summary(valid, err, right)
    goals = check_goals(s, "images")
    plot_position(out_dir / "images_error.png", [r["position_mm"] / 1.0 for r in rows], valid,
                  err, "error against true position (images)")
    summ = {
        "command": command,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git": git_state(),
        "host": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "lib": lib_path or "default",
        "images_dir": str(img_dir),
        "cases": len(rows),
        "skipped_no_sidecar": skipped,
        "wall_s": time.perf_counter() - t0,
        "goals_target": GOALS,
        "goals": goals,
        "ok": all(g["ok"] for g in goals),
        "overall": s,
        "sets": {"images": s},
        "invalid_statuses": {"images": status_counts(valid, [r["status"] for r in rows])},
        "plots": {"images": "images_error.png"},
        "images": rows,
    }
    B = _header_blocks(summ, "plim verify --images: the C detector on frames of known position")
    B.append(("p", f"Frames from {img_dir}: each is read by the firmware's frame stage and "
                   "detector through libplim.so, as plim-detect --frame (band per column "
                   "strip, centre line fitted, band summed along the bars, the reading at "
                   "the foot of the perpendicular from the frame centre); a sidecar that "
                   "names band_rows gets a plain band sum over those rows instead. Error = "
                   "detected minus the sidecar's position_mm, in bits of the sidecar's pitch."
              + (f" Skipped (no sidecar): {', '.join(skipped)}." if skipped else "")))
    B.append(("table", SUMMARY_HEADER, [summary_row("images", s)]))
    B.append(("img", "images_error.png", "error against position"))
    B.append(("p", "Angle and lateral offset: as read by the frame stage, against the "
                   "sidecar's where it gives them."))
    B.append(("table", ["file", "true, mm", "read, mm", "error, bits", "status", "ppb",
                        "direction", "band rows", "angle, deg (read / true)",
                        "lateral, px (read / true)"],
              [[r["file"], f"{r['position_mm']:.4f}",
                "-" if r["read_mm"] is None else f"{r['read_mm']:.4f}",
                "-" if r["error_bits"] is None else f"{r['error_bits']:+.4f}", r["status"],
                f"{r['ppb']:.3f}", r["direction"],
                (f"{r['rows'][0]}..{r['rows'][1]}" if r["rows"] else str(r["band_rows"])),
                f"{_opt(r['read_angle_deg'], 2)} / {_opt(r['angle_deg'], 2)}",
                f"{_opt(r['read_lateral_px'], 1)} / {_opt(r['lateral_px'], 1)}"]
               for r in rows]))
    _write(out_dir, summ, B, fmt_kind)
    return summ
