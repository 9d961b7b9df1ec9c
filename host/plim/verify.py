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
from .errors import PlimError, UsageError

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


# --------------------------------------------------------------------------
# Trajectories through plim-detect (docs/conventions.md section 8)
#
# Every scenario of plim.trajectory, ``count`` trajectories each (trajectory
# k of a run with seed S is plim.trajectory.make(scenario, S + k, frames),
# the same as `plim render --trajectory SCENARIO --seed S+k --count FRAMES`),
# rendered in worker processes and read by the firmware's own programs:
# `plim-detect --track FILE` (the tracked column, docs/conventions.md section
# 8.4) and plain `plim-detect FILE` (the cold column: every profile on its
# own), side by side on the same profiles.

_REPO = Path(__file__).resolve().parents[2]
DETECT_BIN = _REPO / "build" / "bin" / "plim-detect"
TRACK_FIELDS = ("tracking", "sigma_um", "jump")
COLUMNS = ("tracked", "cold")
#: the frames after a fault in which a jump counts as flagged at the fault
JUMP_WINDOW = 3
#: labels that make a frame a fault (a jump there is expected)
FAULT_LABELS = ("kidnap", "stall", "drop", "foreign", "both", "joint", "lifted", "overspeed")

# Frames whose view holds at least this many bits of printed code (the view
# less any joint): the availability goal counts these too, apart.
FULL_VIEW_BITS = 32.0
TRAJ_GOALS = {"wrong": 0, "reacquire_frames": 2, "within_2sigma_pct": (93.0, 97.0),
              "within_3sigma_pct": 99.5, "valid_after_first_pct": 99.9}


def detect_path(path: Optional[str] = None) -> str:
    return str(path) if path else str(DETECT_BIN)


def _probe_lines(binary: str, args: List[str], text: str) -> Tuple[int, list, str]:
    """(exit status, parsed output objects, first line of standard error) of
    plim-detect ARGS on a file holding text."""
    import tempfile
    with tempfile.TemporaryDirectory(prefix="plim-probe-") as d:
        f = Path(d) / "probe.txt"
        f.write_text(text)
        try:
            r = subprocess.run([binary, *args, str(f)], capture_output=True, text=True,
                               timeout=60)
        except (OSError, subprocess.SubprocessError) as e:
            raise PlimError(f"cannot run {binary}: {e}") from None
    objs = []
    for s in r.stdout.splitlines():
        try:
            objs.append(json.loads(s))
        except ValueError:
            pass
    err = r.stderr.strip().replace(str(f), "FILE").replace(binary, Path(binary).name)
    err = err.splitlines()
    return r.returncode, objs, err[0] if err else ""


def probe_detect(binary: str) -> dict:
    """What this plim-detect can do: whether it reads the t= token
    (``t_token``) and has --track with the fields of docs/conventions.md
    section 8.4 (``track``), each with a note saying why not."""
    if not Path(binary).is_file():
        raise PlimError(f"the detector program {binary} is missing: build it with 'make' in "
                        f"{_REPO}")
    if not os.access(binary, os.X_OK):
        raise PlimError(f"the detector program {binary} is not executable")
    flat = " ".join(["30000"] * 128)
    text = f"t=1000 {flat}\nt=2000 {flat}\n"
    caps = {"binary": binary, "binary_id": file_id(binary)}
    try:
        v = subprocess.run([binary, "--version"], capture_output=True, text=True, timeout=30)
        caps["version"] = v.stdout.strip() or v.stderr.strip()
    except (OSError, subprocess.SubprocessError) as e:
        raise PlimError(f"cannot run {binary}: {e}") from None
    rc, objs, err = _probe_lines(binary, [], text)
    caps["t_token"] = bool(objs) and all(o.get("status") != "bad_input" for o in objs)
    caps["t_note"] = ("plim-detect reads the t= token" if caps["t_token"] else
                      "plim-detect does not read the t= token yet (a line starting t= is a "
                      f"malformed line: \"{err}\"): the cold column reads a copy of each file "
                      "without the tokens, line for line")
    rc, objs, err = _probe_lines(binary, ["--track"], text)
    if rc == 2 or not objs:
        caps["track"] = False
        caps["track_note"] = (f"{Path(binary).name} has no --track (exit status {rc}"
                              + (f": \"{err}\"" if err else "") + ")")
    else:
        missing = sorted({k for o in objs for k in TRACK_FIELDS if k not in o})
        bad = [o for o in objs if o.get("status") == "bad_input"]
        if missing:
            caps["track"] = False
            caps["track_note"] = ("plim-detect --track gives no " + ", ".join(missing)
                                  + " (docs/conventions.md section 8.4)")
        elif bad:
            caps["track"] = False
            caps["track_note"] = f"plim-detect --track does not read the t= token (\"{err}\")"
        else:
            caps["track"] = True
            caps["track_note"] = "plim-detect --track"
    return caps


def _run_detect(argv: List[str], lines: List[int], what: str) -> Dict[int, dict]:
    """The readings of plim-detect ARGV, by line number: one for each line in
    ``lines`` (PlimError naming the program and the line otherwise)."""
    try:
        r = subprocess.run(argv, capture_output=True, text=True, timeout=3600)
    except (OSError, subprocess.SubprocessError) as e:
        raise PlimError(f"cannot run {what}: {e}") from None
    if r.returncode != 0:
        err = r.stderr.strip().splitlines()
        raise PlimError(f"{what} failed (exit status {r.returncode})"
                        + (f": {err[0]}" if err else ""))
    out: Dict[int, dict] = {}
    for k, s in enumerate(r.stdout.splitlines(), 1):
        try:
            o = json.loads(s)
        except ValueError:
            raise PlimError(f"{what}: output line {k} is not JSON: {s[:80]!r}") from None
        out[int(o.get("line", -1))] = o
    missing = [ln for ln in lines if ln not in out]
    if missing:
        raise PlimError(f"{what}: no reading for profile line {missing[0]} "
                        f"({len(missing)} of {len(lines)} lines without one)")
    return out


def _column(readings: Dict[int, dict], lines: List[int], pitch_um: int, tracked: bool,
            what: str) -> dict:
    valid, bits, status = [], [], []
    tracking, sigma, jump = [], [], []
    for ln in lines:
        o = readings[ln]
        v = bool(o.get("valid"))
        pu = o.get("position_um")
        if v and not isinstance(pu, (int, float)):
            raise PlimError(f"{what}: line {ln}: a valid reading without position_um")
        valid.append(v)
        bits.append(float(pu) / pitch_um if v else float("nan"))
        status.append(str(o.get("status")))
        if tracked:
            for k in TRACK_FIELDS:
                if k not in o:
                    raise PlimError(f"{what}: line {ln}: no {k} (docs/conventions.md "
                                    "section 8.4)")
            s = o.get("sigma_um")
            tracking.append(bool(o.get("tracking")))
            sigma.append(float(s) / pitch_um if isinstance(s, (int, float)) else float("nan"))
            jump.append(bool(o.get("jump")))
    col = {"valid": valid, "bits": bits, "status": status}
    if tracked:
        col.update(tracking=tracking, sigma_bits=sigma, jump=jump)
    return col


def run_trajectory(job) -> dict:
    """Render one trajectory into a temporary file, read it with plim-detect
    (cold, and --track when available) and return the truth and the
    readings, frame by frame."""
    import tempfile
    from . import trajectory as tj
    scenario, seed, frames, binary, caps = job
    traj = tj.make(scenario, seed, frames)
    truth = []
    with tempfile.TemporaryDirectory(prefix="plim-traj-") as d:
        path = Path(d) / f"{scenario}_{seed}.txt"
        cold_path = path if caps["t_token"] else Path(d) / f"{scenario}_{seed}.cold.txt"
        with open(path, "w") as f:
            g = open(cold_path, "w") if cold_path != path else None
            try:
                head = "# " + traj.describe() + "\n"
                f.write(head)
                if g:
                    g.write(head)
                for line, prof, rec in traj.records():
                    samples = " ".join(map(str, prof.tolist()))
                    f.write(f"t={rec['t_us']} {samples}\n")
                    if g:
                        g.write(samples + "\n")
                    truth.append({"line": line, "t_us": rec["t_us"],
                                  "acceptable_bits": rec["acceptable_bits"],
                                  "tape_bits": rec["tape_bits"],
                                  "direction": rec["direction"],
                                  "code_bits": rec["code_bits_in_view"],
                                  "labels": rec["labels"]})
            finally:
                if g:
                    g.close()
        lines = [t["line"] for t in truth]
        cold = _column(_run_detect([binary, str(cold_path)], lines, "plim-detect"), lines,
                       traj.pitch_um, False, "plim-detect")
        track = None
        if caps["track"]:
            track = _column(_run_detect([binary, "--track", str(path)], lines,
                                        "plim-detect --track"), lines, traj.pitch_um, True,
                            "plim-detect --track")
    return {"scenario": scenario, "seed": int(seed), "frames": traj.frames,
            "rate_hz": traj.rate_hz, "exposure_us": traj.exposure_us, "period": traj.period,
            "kidnaps": list(traj.kidnaps), "describe": traj.describe(), "truth": truth,
            "cold": cold, "tracked": track}


def score_trajectory(r: dict) -> dict:
    """Per-frame errors and flags of one run_trajectory result (added to it)."""
    from . import trajectory as tj
    period = r["period"]
    acc = [t["acceptable_bits"] for t in r["truth"]]
    for name in COLUMNS:
        c = r[name]
        if c is None:
            continue
        err, wrong = [], []
        for v, b, a in zip(c["valid"], c["bits"], acc):
            e = tj.error_bits(b, a, period) if v else None
            err.append(float("nan") if e is None else e)
            wrong.append(tj.is_wrong(v, b if v else None, a, period))
        c["error_bits"] = err
        c["wrong"] = wrong
    return r


def _first(seq_bool) -> Optional[int]:
    for i, v in enumerate(seq_bool):
        if v:
            return i
    return None


def _fault_frames(truth: List[dict]) -> np.ndarray:
    """bool per frame: a fault there or in the JUMP_WINDOW frames before."""
    f = np.array([any(t["labels"][k] for k in FAULT_LABELS) for t in truth], dtype=bool)
    out = f.copy()
    for k in range(1, JUMP_WINDOW + 1):
        out[k:] |= f[:-k]
    return out


def trajectory_figures(results: List[dict]) -> dict:
    """The figures of a set of scored trajectories (one scenario, or all)."""
    fig: dict = {"trajectories": len(results), "frames": 0, "with_tape": 0}
    counted = counted_full = 0
    for name in COLUMNS:
        fig[name] = {"available": all(r[name] is not None for r in results) and bool(results),
                     "valid_after_first": 0, "valid_after_first_full": 0, "wrong": 0,
                     "valid": 0, "wrong_direction": 0}
    sig = {"n": 0, "no_sigma": 0, "k1": 0, "k2": 0, "k3": 0}
    used = {"valid": 0, "tracking": 0}
    jumps = {"total": 0, "at_faults": 0, "elsewhere": 0}
    reacq: List[Optional[int]] = []
    kidnap_notes: List[str] = []
    kidnap_jump = 0
    for r in results:
        truth = r["truth"]
        n = len(truth)
        readable = np.array([bool(t["acceptable_bits"]) for t in truth])
        fig["frames"] += n
        fig["with_tape"] += int(readable.sum())
        firsts = [_first(r[c]["valid"]) for c in COLUMNS if r[c] is not None]
        firsts = [f for f in firsts if f is not None]
        start = min(firsts) if firsts else 0        # never valid: every frame counts
        sel = readable.copy()
        sel[:start] = False
        counted += int(sel.sum())
        full = sel & np.array([t.get("code_bits", 0.0) >= FULL_VIEW_BITS for t in truth])
        counted_full += int(full.sum())
        for name in COLUMNS:
            c = r[name]
            if c is None:
                continue
            v = np.array(c["valid"], dtype=bool)
            w = np.array(c["wrong"], dtype=bool)
            fig[name]["valid_after_first"] += int((v & sel).sum())
            fig[name]["valid_after_first_full"] += int((v & full).sum())
            fig[name]["valid"] += int(v.sum())
            fig[name]["wrong"] += int(w.sum())
        t = r["tracked"]
        if t is not None:
            v = np.array(t["valid"], dtype=bool) & ~np.array(t["wrong"], dtype=bool)
            e = np.abs(np.array(t["error_bits"]))
            s = np.array(t["sigma_bits"])
            has = v & np.isfinite(s) & (s > 0)
            sig["n"] += int(has.sum())
            sig["no_sigma"] += int((v & ~has).sum())
            for k in (1, 2, 3):
                sig[f"k{k}"] += int((has & (e <= k * np.where(has, s, 1.0))).sum())
            used["valid"] += int(np.array(t["valid"], dtype=bool).sum())
            used["tracking"] += int((np.array(t["valid"], dtype=bool)
                                     & np.array(t["tracking"], dtype=bool)).sum())
            j = np.array(t["jump"], dtype=bool)
            at = _fault_frames(truth)
            jumps["total"] += int(j.sum())
            jumps["at_faults"] += int((j & at).sum())
            jumps["elsewhere"] += int((j & ~at).sum())
        for k0 in r["kidnaps"]:
            cold = r["cold"]
            good_c = [i for i in range(k0, n) if cold["valid"][i] and not cold["wrong"][i]]
            if not good_c:
                kidnap_notes.append(f"{r['scenario']} seed {r['seed']} frame {k0}: no right cold "
                                    "reading after the kidnap")
                continue
            if t is None:
                continue
            good_t = [i for i in range(k0, n) if t["valid"][i] and not t["wrong"][i]]
            reacq.append(good_t[0] - good_c[0] if good_t else None)
            if any(t["jump"][i] for i in range(k0, min(n, (good_t[0] if good_t else k0)
                                                        + JUMP_WINDOW + 1))):
                kidnap_jump += 1
    fig["counted"] = counted
    fig["counted_full"] = counted_full
    for name in COLUMNS:
        c = fig[name]
        c["valid_after_first_pct"] = (100.0 * c["valid_after_first"] / counted
                                      if counted and c["available"] else None)
        c["valid_after_first_full_pct"] = (100.0 * c["valid_after_first_full"] / counted_full
                                           if counted_full and c["available"] else None)
        if not c["available"]:
            c["wrong"] = None if name == "tracked" else c["wrong"]
    if fig["tracked"]["available"]:
        fig["sigma"] = {**sig, **{f"within_{k}sigma_pct": (100.0 * sig[f"k{k}"] / sig["n"]
                                                          if sig["n"] else None)
                                  for k in (1, 2, 3)}}
        fig["jumps"] = jumps
        fig["kidnap_jump_flagged"] = kidnap_jump
        fig["tracking_pct"] = (100.0 * used["tracking"] / used["valid"] if used["valid"]
                               else None)
    else:
        fig["sigma"] = None
        fig["jumps"] = None
        fig["kidnap_jump_flagged"] = None
        fig["tracking_pct"] = None
    fig["reacquire_frames"] = reacq
    fig["reacquire_max"] = (None if not reacq or any(x is None for x in reacq)
                            else max(reacq))
    fig["kidnaps"] = sum(len(r["kidnaps"]) for r in results)
    fig["kidnap_notes"] = kidnap_notes
    return fig


TRAJ_GOAL_HEADER = ["scope", "goal", "measured", "", "note"]


def traj_goal_rows(goals: List[dict]) -> List[list]:
    """The goals table of `plim verify --trajectories` and bench_tracking.py."""
    return [[g["scope"], g["goal"],
             "-" if g["value"] is None else (f"{g['value']:.2f} %" if "%" in g["goal"]
                                             else str(g["value"])),
             "ok" if g["ok"] else "**FAILED**", g["note"]] for g in goals]


def trajectory_goals(per_scn: Dict[str, dict], envelope: dict, track_note: str) -> List[dict]:
    """The goals: no wrong reading (both columns, every scenario), kidnap
    re-acquisition <= 2 frames, sigma calibration (envelope scenarios)."""
    G = TRAJ_GOALS
    out = []

    def row(scope, goal, value, ok, note=""):
        out.append({"scope": scope, "goal": goal, "value": value, "ok": bool(ok), "note": note})

    nm = f"not measured: {track_note}"
    for scn, f in per_scn.items():
        row(scn, "wrong readings = 0 (cold)", f["cold"]["wrong"], f["cold"]["wrong"] == 0)
    if envelope["tracked"]["available"] or not per_scn:
        for scn, f in per_scn.items():
            row(scn, "wrong readings = 0 (tracked)", f["tracked"]["wrong"],
                f["tracked"]["wrong"] == 0)
    else:
        row("every scenario", "wrong readings = 0 (tracked)", None, False, nm)
    k = sum(f["kidnaps"] for f in per_scn.values())
    if k:
        re = [x for f in per_scn.values() for x in f["reacquire_frames"]]
        if not envelope["tracked"]["available"]:
            row("kidnap", f"re-acquisition <= {G['reacquire_frames']} frames", None, False, nm)
        elif not re:
            row("kidnap", f"re-acquisition <= {G['reacquire_frames']} frames", None, False,
                "not measured: no kidnap with a right cold reading after it")
        else:
            worst = None if any(x is None for x in re) else max(re)
            row("kidnap", f"re-acquisition <= {G['reacquire_frames']} frames", worst,
                worst is not None and worst <= G["reacquire_frames"],
                "" if worst is not None else "a kidnap never re-acquired")
    va = envelope["tracked"].get("valid_after_first_pct")
    goal = f"valid after the first valid reading >= {G['valid_after_first_pct']:g} % (tracked)"
    if not envelope["tracked"]["available"]:
        row("envelope", goal, None, False, nm)
    else:
        def pc(x):
            return "-" if x is None else f"{x:.2f} %"
        row("envelope", goal, va, va is not None and va >= G["valid_after_first_pct"],
            f"every frame with tape in view; cold {pc(envelope['cold']['valid_after_first_pct'])}")
        vf_ = envelope["tracked"].get("valid_after_first_full_pct")
        row("envelope", goal.replace("(tracked)", f"(tracked, >= {FULL_VIEW_BITS:g} bits of "
                                     "code in view)"), vf_,
            vf_ is not None and vf_ >= G["valid_after_first_pct"],
            f"{envelope['counted_full']} frames; cold "
            f"{pc(envelope['cold']['valid_after_first_full_pct'])}")
    lo, hi = G["within_2sigma_pct"]
    s = envelope["sigma"]
    if s is None:
        row("envelope", f"within 2 sigma {lo:g}..{hi:g} %", None, False, nm)
        row("envelope", f"within 3 sigma >= {G['within_3sigma_pct']:g} %", None, False, nm)
    else:
        v2, v3 = s["within_2sigma_pct"], s["within_3sigma_pct"]
        none = (f"no valid tracked reading has sigma_um > 0 ({s['no_sigma']} with none or 0)"
                if s["n"] == 0 else "")
        row("envelope", f"within 2 sigma {lo:g}..{hi:g} %", v2,
            v2 is not None and lo <= v2 <= hi, none)
        row("envelope", f"within 3 sigma >= {G['within_3sigma_pct']:g} %", v3,
            v3 is not None and v3 >= G["within_3sigma_pct"], none)
    return out


def _pool_map(func, jobs_list: list, jobs: int, progress: Optional[Progress] = None,
              weight=lambda job: 1):
    """func over jobs_list (in order), in ``jobs`` worker processes."""
    if jobs <= 1 or len(jobs_list) <= 1:
        out = []
        for j in jobs_list:
            out.append(func(j))
            if progress:
                progress.update(weight(j))
        return out
    import multiprocessing as mp
    try:
        ctx = mp.get_context("fork")
    except ValueError:
        ctx = mp.get_context()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    finally:
        signal.signal(signal.SIGINT, previous)
    out = []
    with pool:
        for j, res in zip(jobs_list, pool.imap(func, jobs_list)):
            out.append(res)
            if progress:
                progress.update(weight(j))
    return out


def run_trajectories(scenarios: Seq[str], count: int, frames: int, seed: int, jobs: int,
                     binary: str, caps: dict, progress: bool = True) -> List[dict]:
    """run_trajectory and score_trajectory over count trajectories of every
    scenario (trajectory k: seed + k)."""
    jl = [(s, seed + k, frames, binary, caps) for s in scenarios for k in range(count)]
    bar = Progress(len(jl) * frames, "plim verify --trajectories", enabled=progress)
    try:
        res = _pool_map(run_trajectory, jl, jobs, bar, weight=lambda j: j[2])
    finally:
        bar.close()
    return [score_trajectory(r) for r in res]


def summarize_trajectories(results: List[dict], scenarios: Seq[str], caps: dict) -> dict:
    per = {s: trajectory_figures([r for r in results if r["scenario"] == s]) for s in scenarios}
    overall = trajectory_figures(results)
    envelope = trajectory_figures([r for r in results if r["scenario"] != "overspeed"])
    goals = trajectory_goals(per, envelope, caps["track_note"])
    return {"scenarios": per, "overall": overall, "envelope": envelope, "goals": goals,
            "ok": all(g["ok"] for g in goals)}


def _pct(v) -> str:
    return "-" if v is None else f"{v:.2f} %"


def traj_rows(figs: Dict[str, dict]) -> list:
    rows = []
    for name, f in figs.items():
        s = f["sigma"]
        j = f["jumps"]
        rq = f["reacquire_frames"]
        rows.append([
            name, f["trajectories"], f["frames"], f["with_tape"],
            _pct(f["tracked"]["valid_after_first_pct"]), _pct(f["cold"]["valid_after_first_pct"]),
            "-" if f["tracked"]["wrong"] is None else f["tracked"]["wrong"], f["cold"]["wrong"],
            _reacq(f["kidnaps"], rq),
            _pct(f["tracking_pct"]),
            "-" if s is None else " / ".join(_pct(s[f"within_{k}sigma_pct"]) for k in (1, 2, 3)),
            "-" if j is None else f"{j['total']} ({j['at_faults']} at faults)"])
    return rows


def _reacq(kidnaps: int, rq: list) -> str:
    """The kidnaps and the frames each took to re-acquire (a summary past 6)."""
    if not kidnaps:
        return "-"
    if not rq:
        return f"{kidnaps}: -"
    if len(rq) <= 6:
        return f"{kidnaps}: " + ", ".join("never" if x is None else str(x) for x in rq)
    got = [x for x in rq if x is not None]
    never = len(rq) - len(got)
    parts = [f"max {max(got)}, median {float(np.median(got)):g}"] if got else []
    if never:
        parts.append(f"never {never}")
    return f"{kidnaps}: " + ", ".join(parts)


TRAJ_HEADER = ["scenario", "trajectories", "frames", "with tape", "valid tracked", "valid cold",
               "wrong tracked", "wrong cold", "kidnaps: re-acquired after (frames)",
               "tracking used", "within 1 / 2 / 3 sigma", "jumps"]


def plot_trajectories(path: Path, scenario: str, results: List[dict], show: int = 4) -> None:
    """Error and validity against time, tracked against cold, for the first
    ``show`` trajectories of a scenario."""
    plt = _plt()
    rs = results[:show]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5.6), sharex=True,
                                 gridspec_kw={"height_ratios": [3, 2]})
    top = 0.05
    for k, r in enumerate(rs):
        t = np.array([x["t_us"] for x in r["truth"]], dtype=np.float64)
        t = (t - t[0]) * 1e-6
        readable = np.array([bool(x["acceptable_bits"]) for x in r["truth"]])
        for name, colr, ms, y0 in (("cold", "0.6", 5.0, -0.2), ("tracked", "tab:blue", 2.0, 0.2)):
            c = r[name]
            if c is None:
                continue
            v = np.array(c["valid"], dtype=bool)
            w = np.array(c["wrong"], dtype=bool)
            e = np.array(c["error_bits"])
            ok = v & ~w
            a1.plot(t[ok], e[ok], ".", ms=ms, color=colr, alpha=0.8,
                    label=f"{name}" if k == 0 else None)
            if w.any():
                a1.plot(t[w], np.clip(e[w], -1, 1), "x", ms=6, color="tab:red",
                        label="wrong" if k == 0 and name == "cold" else None)
            if ok.any():
                top = max(top, float(np.nanmax(np.abs(e[ok]))) * 1.1)
            a2.plot(t[v], np.full(int(v.sum()), k + y0), "|", ms=5, color=colr)
        blank = ~readable
        if blank.any():
            a2.plot(t[blank], np.full(int(blank.sum()), float(k)), "s", ms=2, color="tab:orange",
                    label="no tape in view" if k == 0 else None)
    a1.set_ylim(-min(top, 1.0), min(top, 1.0))
    a1.set_ylabel("error, bits")
    a1.set_title(f"{scenario}: error against time (first {len(rs)} trajectories)"
                 + ("" if any(r["tracked"] is not None for r in rs)
                    else "; tracked: not available"))
    a1.legend(fontsize=8, loc="upper right")
    a2.set_yticks(range(len(rs)), [f"#{k}" for k in range(len(rs))])
    a2.set_ylim(-0.6, len(rs) - 0.4)
    a2.set_ylabel("valid (tracked above, cold below)")
    a2.set_xlabel("time since the first frame, s")
    if a2.get_legend_handles_labels()[0]:
        a2.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _traj_compact(r: dict) -> dict:
    """One trajectory's truth and readings, for trajectories.jsonl."""
    def col(c):
        if c is None:
            return None
        out = {"valid": c["valid"], "status": c["status"],
               "bits": [None if not v else round(b, 6) for v, b in zip(c["valid"], c["bits"])],
               "wrong": c["wrong"]}
        for k in ("tracking", "jump"):
            if k in c:
                out[k] = c[k]
        if "sigma_bits" in c:
            out["sigma_bits"] = [None if not math.isfinite(s) else s for s in c["sigma_bits"]]
        return out
    return {"scenario": r["scenario"], "seed": r["seed"], "frames": r["frames"],
            "rate_hz": r["rate_hz"], "exposure_us": r["exposure_us"], "kidnaps": r["kidnaps"],
            "describe": r["describe"],
            "line": [t["line"] for t in r["truth"]], "t_us": [t["t_us"] for t in r["truth"]],
            "acceptable_bits": [t["acceptable_bits"] for t in r["truth"]],
            "labels": [[k for k, v in t["labels"].items() if v] for t in r["truth"]],
            "cold": col(r["cold"]), "tracked": col(r["tracked"])}


def verify_trajectories(out_dir: Path, count: int = 3, frames: int = 500, seed: int = 1,
                        jobs: int = 1, scenarios: Optional[Seq[str]] = None,
                        binary: Optional[str] = None, fmt_kind: str = "md",
                        progress: bool = True,
                        command: str = "plim verify --trajectories") -> dict:
    """Every scenario through plim-detect (--track and cold): report, plots,
    summary.json and trajectories.jsonl in out_dir; the summary."""
    from . import trajectory as tj
    t0 = time.perf_counter()
    scenarios = list(scenarios or tj.SCENARIOS)
    binary = detect_path(binary)
    caps = probe_detect(binary)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = run_trajectories(scenarios, count, frames, seed, jobs, binary, caps, progress)
    t_run = time.perf_counter() - t0
    figs = summarize_trajectories(results, scenarios, caps)
    plots = {}
    for s in scenarios:
        name = f"traj_{s}.png"
        plot_trajectories(out_dir / name, s, [r for r in results if r["scenario"] == s])
        plots[s] = name
    with open(out_dir / "trajectories.jsonl", "w") as f:
        for r in results:
            f.write(json.dumps(_traj_compact(r), separators=(",", ":")) + "\n")
    wrongs = []
    for r in results:
        for name in COLUMNS:
            c = r[name]
            if c is None:
                continue
            for i, w in enumerate(c["wrong"]):
                if w and len(wrongs) < 30:
                    t = r["truth"][i]
                    wrongs.append({"scenario": r["scenario"], "seed": r["seed"], "column": name,
                                   "frame": i, "line": t["line"], "t_us": t["t_us"],
                                   "read_bits": c["bits"][i],
                                   "acceptable_bits": t["acceptable_bits"],
                                   "labels": [k for k, v in t["labels"].items() if v]})
    summ = {
        "command": command,
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "git": git_state(),
        "host": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "detector": caps,
        "seed": seed, "count": count, "frames": frames, "jobs": jobs,
        "scenarios_run": scenarios,
        "trajectories": len(results),
        "frames_total": sum(r["frames"] for r in results),
        "run_s": t_run,
        "wall_s": time.perf_counter() - t0,
        "wrong_bits": tj.WRONG_BITS,
        "goals_target": TRAJ_GOALS,
        **figs,
        "wrong_readings": wrongs,
        "plots": plots,
        "trajectories_file": "trajectories.jsonl",
        "reproduce": "trajectory k of scenario S: plim render --trajectory S --seed "
                     f"{seed}+k --count {frames} (plim.trajectory.make(S, {seed} + k, {frames}))",
    }
    _write_traj_report(out_dir, summ, fmt_kind)
    return summ


def _write_traj_report(out_dir: Path, summ: dict, kind: str) -> None:
    from . import trajectory as tj
    caps = summ["detector"]
    B = [("h", 1, "plim verify --trajectories: the firmware on sequences of frames"),
         ("p", f"Command: `{summ['command']}`; {summ['date']}; git {summ['git']}; "
               f"{caps['binary']} ({caps.get('version', '?')}, {caps['binary_id']}); "
               f"{summ['host']}; {summ['trajectories']} trajectories ({summ['count']} per "
               f"scenario, {summ['frames']} frames each, seeds {summ['seed']}.."
               f"{summ['seed'] + summ['count'] - 1}), {summ['frames_total']} frames in "
               f"{summ['wall_s']:.1f} s with {summ['jobs']} processes."),
         ("p", "Tracked column: " + (caps["track_note"] if caps["track"] else
                                     f"NOT AVAILABLE, {caps['track_note']}: its figures and "
                                     "goals are not measured.")
               + " Cold column: plain plim-detect, every profile on its own; "
               + caps["t_note"] + "."),
         ("h", 2, "Goals"),
         ("p", "PASS: every goal holds." if summ["ok"] else "FAIL: some goals do not hold."),
         ("table", TRAJ_GOAL_HEADER, traj_goal_rows(summ["goals"])),
         ("h", 2, "Scenarios"),
         ("table", TRAJ_HEADER,
          traj_rows({**summ["scenarios"], "all": summ["overall"],
                     "envelope (all but overspeed)": summ["envelope"]})),
         ("p", "Truth: the printed coordinate under the reference point at the middle of the "
               "exposure (docs/conventions.md section 8.2); a stretch printed for another "
               "position reads right as its code's coordinate, either code's while the view "
               "holds both, and a view with no tape has no right reading but not valid. A "
               f"reading is wrong when it is valid and more than {tj.WRONG_BITS} bit from every "
               "right coordinate. With tape: frames whose view holds tape (a right reading "
               "exists). Valid: the valid readings among the frames with tape from the "
               "trajectory's first valid reading (either column's) on. Kidnap re-acquisition: from the first frame after the "
               "kidnap that plim-detect reads right cold to the first right tracked reading "
               "(negative: the tracked reading came first). Tracking used: the valid tracked "
               "readings that say tracking (decoded against the track). Sigma: the valid "
               "tracked readings "
               "that are not wrong, |error| <= k sigma_um (envelope row: the goal). Jumps: "
               f"tracked readings flagged jump; at faults: on a frame labelled "
               f"{', '.join(FAULT_LABELS)} or up to {JUMP_WINDOW} frames after one."),
         ]
    notes = summ["overall"]["kidnap_notes"]
    if notes:
        B.append(("p", "Kidnaps left out: " + "; ".join(notes) + "."))
    B.append(("h", 2, "Wrong readings"))
    if summ["wrong_readings"]:
        B.append(("table", ["scenario", "seed", "column", "frame", "line", "t, us", "read, bits",
                            "right, bits", "labels"],
                  [[w["scenario"], w["seed"], w["column"], w["frame"], w["line"], w["t_us"],
                    f"{w['read_bits']:.3f}",
                    ", ".join(f"{a:.3f}" for a in w["acceptable_bits"]) or "none",
                    ", ".join(w["labels"]) or "-"] for w in summ["wrong_readings"]]))
    else:
        B.append(("p", "None."))
    B.append(("h", 2, "Per scenario"))
    for s, f in summ["scenarios"].items():
        B.append(("h", 3, s))
        B.append(("p", tj.SCENARIO_HELP[s] + "."))
        B.append(("img", summ["plots"][s], f"{s}: error and validity against time"))
    B.append(("p", "Per frame: " + summ["trajectories_file"] + " (one object per trajectory: "
                   "lines, times, right readings, labels, both columns' readings). Reproduce: "
                   + summ["reproduce"] + "."))
    _write(out_dir, summ, B, kind)
