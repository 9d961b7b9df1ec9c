"""build/bin/plim-detect --track over a rendered trajectory (plim.trajectory,
written in the trajectory text form): its readings and the truth, frame for
frame."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import List, Tuple

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "build" / "bin" / "plim-detect"


def read_tracked(traj, path: Path) -> Tuple[List[dict], List[dict]]:
    """Write TRAJ's profiles to PATH (t=MICROSECONDS, then the samples) and
    read them with plim-detect --track: (readings, truth records)."""
    truth = []
    with open(path, "w") as f:
        for _, prof, rec in traj.records():
            f.write(f"t={rec['t_us']} " + " ".join(map(str, prof.tolist())) + "\n")
            truth.append(rec)
    out = subprocess.run([str(BIN), "--track", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    readings = [json.loads(x) for x in out.stdout.splitlines()]
    assert len(readings) == len(truth)
    return readings, truth
