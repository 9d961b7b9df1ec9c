#!/usr/bin/env python3
"""Golden line profiles for the C detector tests (tests/firmware/test_detect.c).

Renders a fixed list of scenes with host/plim/render.py (seeded, so the file
is reproducible) and writes tests/firmware/golden/det_cases.txt:

    # case NAME n ppb position_bits reverse linear expect tol_bits degree poly
    <samples>

expect: "valid" (must read valid within tol_bits of the truth), "invalid"
(must not read valid), "any" (may be invalid but never wrong).
linear: 1 when the scene has no tilt or distortion, so the test can check
the stages against the exact mapping T(u) = position + (u - N/2)/ppb.

Usage: .venv/bin/python tools/gen_golden.py [OUT]
"""

import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "host"))

from plim import render, sequence  # noqa: E402

P16 = sequence.primitive_polys(16)
P7 = sequence.primitive_polys(7)

CASES = [
    # name, expect, tol, scene fields
    ("clean_forward", "valid", 0.002, dict(n=1024, ppb=6.3, position_bits=30000.37)),
    ("clean_reverse", "valid", 0.002, dict(n=1024, ppb=4.1, position_bits=12345.6, reverse=True)),
    ("small_view", "valid", 0.03, dict(n=128, ppb=3.9, position_bits=700.2, cnr=200.0)),
    ("wide_view_tilt_distortion", "valid", 0.005,
     dict(n=4096, ppb=2.6, position_bits=50000.5, tilt=0.02, distortion=0.02)),
    ("blur_motion_spread", "valid", 0.03,
     dict(n=1024, ppb=5.0, position_bits=22222.8, blur_px=1.2, motion_bits=0.4,
          spread_bits=0.12, cnr=30.0)),
    ("noisy_wide_bars", "valid", 0.03, dict(n=2048, ppb=8.0, position_bits=4321.1, cnr=10.0)),
    ("dirt", "valid", 0.05,
     dict(n=1024, ppb=5.0, position_bits=40000.4, cnr=100.0,
          dirt=((-30.0, 2.5, 0.05), (22.0, 2.0, 1.05)))),
    ("dim_uneven_8bit", "valid", 0.01,
     dict(n=1024, ppb=7.2, position_bits=999.9, level=0.15, gradient=0.25, vignetting=-0.15,
          black=0.4, depth=8, rows=4, reverse=True)),
    ("other_id_16", "invalid", 0.0, dict(n=1024, ppb=5.5, position_bits=3000.5,
                                          poly=int(P16[5]))),
    ("marker_7_id11", "invalid", 0.0, dict(n=512, ppb=4.2, position_bits=60.3, degree=7,
                                           poly=int(P7[11]))),
]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else os.path.join(ROOT, "tests", "firmware", "golden", "det_cases.txt")
    lines = ["# Golden profiles for tests/firmware/test_detect.c, by tools/gen_golden.py."]
    for i, (name, expect, tol, fields) in enumerate(CASES):
        sc = render.Scene(**fields)
        prof = render.render_profile(sc, np.random.default_rng(1000 + i))
        linear = int(sc.tilt == 0 and sc.distortion == 0)
        lines.append(f"# case {name} {sc.n} {sc.ppb!r} {sc.position_bits!r} {int(sc.reverse)} "
                     f"{linear} {expect} {tol} {sc.degree} 0x{sc.poly:X}")
        lines.append(" ".join(str(int(v)) for v in prof))
    rng = np.random.default_rng(77)
    for kind in render.DISTRACTOR_KINDS:
        prof = render.render_distractor(kind, rng, 1024)
        lines.append(f"# case distractor_{kind} 1024 0 0 0 0 invalid 0 16 0x1002D")
        lines.append(" ".join(str(int(v)) for v in prof))
    with open(out + ".tmp", "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(out + ".tmp", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
