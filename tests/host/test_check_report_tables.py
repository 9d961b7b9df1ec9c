"""tools/check_report_tables.py: the report's text is a required argument,
bad files get a clear error, and a table in the report's layout is checked
row by row against plim.sequence."""

import importlib.util
from pathlib import Path

import pytest

from plim import sequence as sq

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT / "tools" / "check_report_tables.py"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("check_report_tables", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def family7_table(misprint_id=None):
    """Table 1 of the report as its plain text lays it out: the 18 IDs of
    family 7, word and first 28 bits, one row's word misprinted if asked."""
    lines = ["Marker ID\tGenerating Polynomial\tPseudo-Random Sequence"]
    for ident, word in enumerate(sq.primitive_polys(7)):
        bits = "".join(map(str, sq.Sequence(7, ident=ident).window(0, 28)))
        digits = sq.poly_binary(int(word), 7)
        if ident == misprint_id:
            digits = digits[:4] + digits[5] + digits[4] + digits[6:]
        lines.append(f"{ident}\t{digits}\t{bits}...")
    lines.append("Table 1: The 18 orthogonal sequences possible with a 7th degree Modulo-2 "
                 "pseudo-random polynomial. The first 28 bits only are shown, the sequence "
                 "repeats after 127 bits")
    return "\n".join(lines) + "\n"


def test_the_report_is_a_required_argument(tool, capsys):
    with pytest.raises(SystemExit) as e:
        tool.main([])
    assert e.value.code == 2
    assert "REPORT.txt" in capsys.readouterr().err


def test_a_missing_file_is_named(tool, tmp_path, capsys):
    missing = tmp_path / "nowhere.txt"
    assert tool.main([str(missing)]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err and "No such file" in err


def test_a_file_without_tables_is_refused(tool, tmp_path, capsys):
    other = tmp_path / "other.txt"
    other.write_text("Some text\nTable 9: not after a header\n")
    assert tool.main([str(other)]) == 1
    err = capsys.readouterr().err
    assert str(other) in err and "no table found" in err


def test_a_correct_table_agrees_exactly(tool, tmp_path, capsys):
    report = tmp_path / "report.txt"
    report.write_text(family7_table())
    assert tool.main([str(report)]) == 0
    out = capsys.readouterr().out
    assert "18 of 18 rows agree exactly" in out
    assert "implementation == independent brute force: True" in out


def test_a_misprinted_word_is_found(tool, tmp_path, capsys):
    report = tmp_path / "report.txt"
    report.write_text(family7_table(misprint_id=5))
    assert tool.main([str(report)]) == 0
    out = capsys.readouterr().out
    assert "17 of 18 rows agree exactly" in out
    finding = [ln for ln in out.split("FINDINGS", 1)[1].splitlines() if ln.startswith("1 | 5 |")]
    assert len(finding) == 1 and "polynomial digits differ" in finding[0]
