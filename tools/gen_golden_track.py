#!/usr/bin/env python3
"""Golden line profiles for the tracking tests (tests/firmware/test_track.c).

Renders scenes with host/plim/render.py (seeded, so the file is
reproducible) and writes tests/firmware/golden/track_cases.txt:

    # track KIND NAME n ppb position_bits reverse
    <samples>

Kinds:
  view     32 views drawn over the docs/conventions.md section 4 envelope
           (N 128..1024), for the windows around and away from the truth;
  dirty32  views of 32..40 bits with dirt that the cold detector does not
           read as valid and a window of +-2 bits around the truth does
           (chosen by running the C library: build it first);
  retry    a view whose tracked reading comes from a later decode (a second
           look or round): valid when the limit allows its bound plus
           DET_RETRY_LOG2 (4) bits, not valid at its bound plus 2;
  erased   a view whose samples over 40 % of it (right of the reference
           point) are set to the middle of its range: a grey stretch at
           the slicing threshold, over a quarter of the cells erasures
           (beyond the envelope's dirt).

Usage: .venv/bin/python tools/gen_golden_track.py [OUT]
"""

import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "host"))

from plim import native, render  # noqa: E402

VIEWS = 32
DIRTY32 = 3


def prior(scene, half=2.0):
    t = scene.position_bits
    return {"lo_bits": t - half, "hi_bits": t + half, "reverse": scene.reverse, "ppb": scene.ppb}


def line(kind, name, sc, prof):
    return [f"# track {kind} {name} {sc.n} {sc.ppb!r} {sc.position_bits!r} {int(sc.reverse)}",
            " ".join(str(int(v)) for v in prof)]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else os.path.join(ROOT, "tests", "firmware", "golden",
                                            "track_cases.txt")
    det = native.Detector(native.Library())
    lines = ["# Golden profiles for tests/firmware/test_track.c, by tools/gen_golden_track.py."]
    for j in range(VIEWS):
        rng = np.random.default_rng([4242, 1, j])
        sc = render.sample_scene(rng, n=int(math.floor(128 * 8 ** rng.random())))
        lines += line("view", f"view{j}", sc, render.render_profile(sc, rng))
    found = 0
    for j in range(5000):
        if found == DIRTY32:
            break
        rng = np.random.default_rng([4242, 2, j])
        n = int(rng.integers(128, 400))
        bits = float(rng.uniform(32.0, 40.0))
        sc = render.sample_scene(rng, n=n, ppb=n / bits)
        if not sc.dirt:
            continue
        prof = render.render_profile(sc, rng)
        if det.run(prof)["valid"] or not det.run_prior(prof, prior(sc))["valid"]:
            continue
        lines += line("dirty32", f"dirty32_{found}", sc, prof)
        found += 1
    if found != DIRTY32:
        print(f"gen_golden_track: only {found} dirty32 views", file=sys.stderr)
        return 1
    for j in range(20000):
        rng = np.random.default_rng([4242, 3, j])
        sc = render.sample_scene(rng, n=int(rng.integers(128, 1024)))
        prof = render.render_profile(sc, rng)
        r = det.run_prior(prof, prior(sc))
        if not r["valid"]:
            continue
        f = r["false_log2"]
        lim = {"max_false_log2_q16": int(math.floor((f + 2.0) * 65536))}
        strict = native.Detector(det.lib, **lim)
        if lim["max_false_log2_q16"] > 0 or strict.run_prior(prof, prior(sc))["valid"]:
            continue
        loose = native.Detector(det.lib, max_false_log2_q16=int(math.ceil((f + 4.01) * 65536)))
        if not loose.run_prior(prof, prior(sc))["valid"]:
            continue
        lines += line("retry", "retry0", sc, prof)
        break
    else:
        print("gen_golden_track: no retry view", file=sys.stderr)
        return 1
    sc = render.Scene(n=1024, ppb=6.0, position_bits=20000.3, cnr=200.0)
    prof = render.render_profile(sc, np.random.default_rng(7))
    prof[563:973] = (int(prof.min()) + int(prof.max())) // 2  # grey: at the threshold
    lines += line("erased", "erased0", sc, prof)
    with open(out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(out + ".tmp", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
