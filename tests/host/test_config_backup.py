"""The configuration backup (``plim config dump``, the web page's backup):
each register's line carries, as its comment, the first sentence of the
register's description, whole. A full stop inside parentheses or one not
followed by a capital letter (``(1200 .. 115200)``) does not end it.

The backup is made from the register map's defaults by a stand-in for the
sensor that answers only what dump_text asks (get_config, settings); the
real sensor's backup is checked in tests/integration/test_web_server.py."""

from __future__ import annotations

import re

import pytest

pytest.importorskip("pymodbus")
pytest.importorskip("serial")

from plim import cmd_modbus  # noqa: E402
from plim import modbus as mb  # noqa: E402
from plim import registers as R  # noqa: E402


class DefaultsSensor:
    """What dump_text reads from a sensor, here the map's defaults."""
    slave = 1
    link = "tcp:127.0.0.1:1502"

    def get_config(self):
        return {reg.name: reg.default for reg in mb._CONFIG_REGS}

    def settings(self):
        return {"map_version": R.MAP_VERSION, "firmware_version": "0.1"}


@pytest.fixture(scope="module")
def comments():
    """name -> the comment of its line in the backup, as written."""
    text = cmd_modbus.dump_text(DefaultsSensor())
    out = {}
    for line in text.splitlines():
        m = re.match(r"(\w+)=\S*\s+# (.*)$", line)
        if m:
            out[m.group(1)] = m.group(2)
    assert set(out) == {reg.name for reg in mb._CONFIG_REGS}
    # the file loads back as it was written
    assert cmd_modbus.parse_dump(text, "backup.txt") == DefaultsSensor().get_config()
    return out


def test_the_baud_comment_keeps_the_range_in_parentheses(comments):
    assert comments["baud"] == "baud: Baud rate / 100 (1200 .. 115200)"


@pytest.mark.parametrize("reg", mb._CONFIG_REGS, ids=lambda r: r.name)
def test_every_comment_is_the_first_whole_sentence_of_the_description(comments, reg):
    note = cmd_modbus.unit_note(reg.name)
    comment = comments[reg.name]
    if note:
        assert comment.startswith(note + ": ")
        comment = comment[len(note) + 2:]
    doc = reg.doc
    assert doc.startswith(comment), (comment, doc)
    assert comment and not comment.endswith((".", " "))
    # parentheses are whole: no sentence ends inside them
    assert comment.count("(") == comment.count(")"), comment
    # what follows is the full stop that ends it and either nothing or the
    # next sentence, which begins with a capital letter
    rest = doc[len(comment):]
    assert rest == "." or re.match(r"\. [A-Z]", rest), (comment, rest)
