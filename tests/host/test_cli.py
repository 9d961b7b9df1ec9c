"""The plim command line, in-process (plim.cli.main)."""

import io

import pytest

from plim import cli


def run(argv):
    out = io.StringIO()
    code = cli.main(argv, out=out)
    return code, out.getvalue()


def test_polys_degree_7_is_table_1():
    code, text = run(["polys", "--degree", "7"])
    assert code == 0
    lines = text.splitlines()
    assert len(lines) == 18
    assert lines[0] == "0\t0x83\t10000011"
    assert lines[6] == "6\t0xAB\t10101011"   # the report's Figure 4 example, ID 6
    assert lines[17] == "17\t0xFD\t11111101"


def test_polys_degree_16_count():
    code, text = run(["polys", "--degree", "16"])
    assert code == 0
    lines = text.splitlines()
    assert len(lines) == 2048
    assert lines[0] == "0\t0x1002D\t10000000000101101"


def test_sequence_test_vector():
    code, text = run(["sequence", "--degree", "16", "--id", "0", "--count", "48"])
    assert code == 0
    assert text == "100000000000000010111101000010110101101000011111\n"


def test_sequence_start_and_poly():
    code, text = run(["sequence", "--degree", "7", "--poly", "0x83", "--start", "7", "--count", "8"])
    assert code == 0 and text == "11111110\n"


def test_families_table():
    code, text = run(["families", "--pitch-mm", "1", "--window", "32"])
    assert code == 0
    rows = [l.split("\t") for l in text.splitlines() if not l.startswith("#")]
    assert rows[0][0] == "degree"
    by_degree = {int(r[0]): r for r in rows[1:]}
    assert sorted(by_degree) == list(range(7, 25))
    assert by_degree[7][1] == "18" and by_degree[16][1] == "2048"
    assert by_degree[16][2] == "65535" and by_degree[16][3] == "65.535"
    # the report's section 4 figure: (2^16-1)/2^32 = 1.5e-5
    assert float(by_degree[16][4]) == pytest.approx(65535 / 2**32, rel=5e-3)
    assert float(by_degree[7][5]) == pytest.approx(18 * 127 / 2**32, rel=5e-3)


@pytest.mark.parametrize("argv,needle", [
    (["polys", "--degree", "6"], "degree must be in 7..24 (got 6)"),
    (["polys", "--degree", "25"], "degree must be in 7..24 (got 25)"),
    (["sequence", "--degree", "7", "--id", "18", "--count", "4"], "ID must be in 0..17"),
    (["sequence", "--degree", "7", "--count", "-1"], "--count must be 0 or more"),
    (["sequence", "--degree", "7", "--start", "127", "--count", "1"], "--start must be in 0..126"),
    (["sequence", "--degree", "16", "--poly", "0x10001", "--count", "1"], "not a primitive"),
    (["families", "--pitch-mm", "0"], "--pitch-mm must be greater than 0"),
])
def test_bad_input_one_line_error_exit_2(argv, needle, capsys):
    code, text = run(argv)
    err = capsys.readouterr().err
    assert code == 2
    assert text == ""
    assert err.count("\n") == 1 and needle in err


def test_bad_option_usage_exit_2(capsys):
    code, _ = run(["polys", "--degree", "seven"])
    assert code == 2
    assert "usage:" in capsys.readouterr().err


def test_help_exits_0(capsys):
    code, _ = run(["sequence", "--help"])
    assert code == 0
    assert "--count" in capsys.readouterr().out
