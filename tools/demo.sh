#!/usr/bin/env bash
# demo.sh - the README's main job, as far as the product goes today.
# Today: the sequence library. The simulated axis served over Modbus comes
# with the sensor (plim-sensor); this script grows with it.
set -euo pipefail
cd "$(dirname "$0")/.."
PLIM=.venv/bin/plim
echo "== make demo: the PLIM sequence library (the simulated axis arrives with plim-sensor)"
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
