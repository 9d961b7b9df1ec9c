"""The register map has one definition (firmware/registers.toml): the
checked-in products of tools/gen_registers.py must be exactly what it gives
now, so the C header, the Python module and docs/registers.md cannot drift."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GEN = ROOT / "tools" / "gen_registers.py"
TABLE = ROOT / "firmware" / "registers.toml"


def test_python_module_and_docs_are_what_the_table_gives():
    r = subprocess.run([sys.executable, GEN, TABLE, "--py", ROOT / "host/plim/registers.py",
                        "--md", ROOT / "docs/registers.md", "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_built_c_header_is_what_the_table_gives():
    header = ROOT / "build" / "gen" / "plim_registers.h"
    r = subprocess.run([sys.executable, GEN, TABLE, "--c", header, "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_check_fails_on_a_stale_copy(tmp_path):
    stale = tmp_path / "registers.py"
    stale.write_text((ROOT / "host/plim/registers.py").read_text().replace("MAP_SIZE = ", "MAP_SIZE = 1 + "))
    r = subprocess.run([sys.executable, GEN, TABLE, "--py", stale, "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "registers.py" in r.stderr


def test_overlapping_registers_are_refused(tmp_path):
    bad = tmp_path / "r.toml"
    bad.write_text(TABLE.read_text().replace("addr = 3\n", "addr = 1\n", 1))
    r = subprocess.run([sys.executable, GEN, bad, "--py", tmp_path / "x.py"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "overlap" in r.stderr
