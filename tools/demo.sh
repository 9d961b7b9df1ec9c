#!/usr/bin/env bash
# demo.sh - the README's main job, as far as the product goes today.
# Today: the sequence library and the detector on rendered profiles. The
# simulated axis served over Modbus comes with the sensor (plim-sensor);
# this script grows with it.
set -euo pipefail
cd "$(dirname "$0")/.."
PLIM=.venv/bin/plim
echo "== make demo: the sequence library and the detector (the simulated axis arrives with plim-sensor)"
echo
echo "== Families: IDs, tape length at 1 mm pitch, false-detection bound for 32 bits seen"
$PLIM families --pitch-mm 1 --window 32
echo
echo "== The default tape (M=16, ID 0), 32 bits from bit 40000:"
bits=$($PLIM sequence --degree 16 --id 0 --start 40000 --count 32)
echo "$bits"
echo
echo "== Looking those bits up with the firmware core (build/lib/libplim.so):"
.venv/bin/python - "$bits" <<'PY'
import sys
from plim import native
bits = sys.argv[1]
lib = native.Library()
seq = lib.sequence(16, ident=0)
for off in (0, 7, 16):
    w = sum(int(b) << j for j, b in enumerate(bits[off:off + 16]))
    fwd = seq.locate(w)
    rev_bits = bits[off:off + 16][::-1]
    r = sum(int(b) << j for j, b in enumerate(rev_bits))
    rev = seq.locate(r, reverse=True)
    print(f"  16 bits from offset {off:2d}: forward -> bit {fwd}   read reversed -> bit {rev}")
PY
echo
echo "== The firmware detector (build/bin/plim-detect) on rendered camera line profiles:"
.venv/bin/python - <<'PY'
import json, subprocess
import numpy as np
from plim import render
rng = np.random.default_rng(2026)
scenes = [render.sample_scene(rng, cnr=float(c), dirt=()) for c in (20, 50, 200, 1000, 60)]
lines = [" ".join(map(str, render.render_profile(s, rng))) for s in scenes]
out = subprocess.run(["build/bin/plim-detect"], input="\n".join(lines) + "\n",
                     capture_output=True, text=True).stdout.splitlines()
print(f"  {'true mm':>12} {'read mm':>12} {'error um':>9} {'ppb':>6} {'dir':>8} {'bits':>5}  status")
for s, line in zip(scenes, out):
    r = json.loads(line)
    t = s.truth()["position_mm"]
    if r["valid"]:
        e = r["position_um"] - t * 1000
        print(f"  {t:12.4f} {r['position_um'] / 1000:12.4f} {e:9.2f} {r['ppb']:6.2f} {r['direction']:>8} {r['bits']:5d}  ok")
    else:
        print(f"  {t:12.4f} {'-':>12} {'-':>9} {'-':>6} {'-':>8} {r['bits']:5d}  {r['status']}")
PY
