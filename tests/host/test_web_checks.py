"""plim web's checks that need no sensor: the form's table from the register
map, the values of a write, tape manifests, the listen address, and the
refusals of the request guard (Origin, token, JSON body, Host) through
Flask's test client on a link to nothing (a refused request never opens it)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("flask")

from plim import cmd_web, webapp  # noqa: E402
from plim.registers import REGISTERS  # noqa: E402
from plim.modbus import ModbusUsageError  # noqa: E402


def test_the_form_has_every_configuration_register_with_its_range_and_default():
    table = {e["name"]: e for e in webapp.register_table()}
    assert list(table) == [r.name for r in REGISTERS if r.access == "rw"]
    assert (table["hold_ms"]["min"], table["hold_ms"]["max"], table["hold_ms"]["unit"],
            table["hold_ms"]["default"]) == (0, 10000, "ms", "0")
    assert table["baud"]["choices"][0] == "1200" and table["baud"]["default"] == "19200"
    assert table["parity"]["choices"] == ["none", "odd", "even"]
    assert table["offset"]["min"] == -1000000000 and table["offset"]["unit"] == "um"
    assert table["slave"]["at_restart"] and not table["hold_ms"]["at_restart"]
    assert "command" not in table


def test_values_are_checked_all_before_any_is_taken():
    assert webapp.parse_values({"hold_ms": "200", "baud": "9600", "parity": "odd",
                                "offset": -1500}) == \
        {"hold_ms": 200, "baud": 96, "parity": 1, "offset": -1500}
    with pytest.raises(webapp.Refused) as e:
        webapp.parse_values({"hold_ms": "200", "min_bits": "2000", "tape_id": "x"})
    assert set(e.value.extra["errors"]) == {"min_bits", "tape_id"}
    assert e.value.status == 400 and str(e.value).startswith("nothing written")
    for bad in (None, {}, [], "hold_ms=1"):
        with pytest.raises(webapp.Refused):
            webapp.parse_values(bad)


def test_a_manifest_gives_the_tape_registers_or_a_refusal():
    assert webapp.tape_values(json.dumps({"family": 16, "id": 3, "pitch_um": 800})) == \
        {"tape_degree": 16, "tape_id": 3, "pitch": 800}
    # the manifest's rules allow 1 um; the sensor's pitch register does not
    with pytest.raises(webapp.Refused, match="cannot take this tape"):
        webapp.tape_values(json.dumps({"family": 16, "id": 0, "pitch_um": 5}))


def test_the_listen_address():
    assert cmd_web.parse_listen("127.0.0.1:8080") == ("127.0.0.1", 8080)
    assert cmd_web.parse_listen(":0") == ("127.0.0.1", 0)
    assert cmd_web.parse_listen("[::1]:9000") == ("::1", 9000)
    for bad in ("8080", "host", "1.2.3.4:99999"):
        with pytest.raises(ModbusUsageError):
            cmd_web.parse_listen(bad)
    assert cmd_web.is_loopback("127.0.0.2") and cmd_web.is_loopback("::1")
    assert cmd_web.is_loopback("localhost") and not cmd_web.is_loopback("0.0.0.0")
    assert not cmd_web.is_loopback("192.0.2.7")


@pytest.fixture
def web():
    # a link nobody listens on: a request that passed the guard would fail
    # with 502, one refused by it never gets that far
    link = webapp.Link("tcp:127.0.0.1:9", timeout=0.2)
    app = webapp.create_app(link)
    return app, app.test_client()


def token_of(client) -> str:
    html = client.get("/").get_data(as_text=True)
    return html.split('name="plim-token" content="', 1)[1].split('"', 1)[0]


def test_the_guard_refuses_before_the_sensor_is_asked(web):
    app, c = web
    token = token_of(c)
    ok = {"Origin": "http://localhost", "X-PLIM-Token": token}
    body = json.dumps({"values": {"hold_ms": "5"}})
    cases = [
        ({"X-PLIM-Token": token}, "application/json", 403),                 # no Origin
        ({**ok, "Origin": "http://localhost.evil"}, "application/json", 403),
        ({**ok, "Origin": "https://localhost"}, "application/json", 403),   # another scheme
        ({"Origin": "http://localhost"}, "application/json", 403),          # no token
        ({**ok, "X-PLIM-Token": "x" + token}, "application/json", 403),
        (ok, "text/plain", 415),
        ({**ok, "Host": "evil.example"}, "application/json", 403),
    ]
    for headers, ctype, status in cases:
        r = c.post("/api/config", data=body, headers=headers, content_type=ctype)
        assert r.status_code == status, (headers, ctype, r.get_json())
    assert app.extensions["plim"]["writes"] == 0
    assert app.extensions["plim"]["refused"] == len(cases)
    # the same request with the Origin and the token gets past the guard
    # (and fails at the sensor, which is not there)
    r = c.post("/api/config", data=body, headers=ok, content_type="application/json")
    assert r.status_code == 502 and "cannot connect" in r.get_json()["error"]
    # a bad value is refused by the check, before the link
    r = c.post("/api/config", data=json.dumps({"values": {"hold_ms": "-5"}}), headers=ok,
               content_type="application/json")
    assert r.status_code == 400


def test_the_page_comes_with_its_script_and_no_outside_resource(web):
    app, c = web
    html = c.get("/").get_data(as_text=True)
    assert 'src="/static/app.js"' in html and 'href="/static/style.css"' in html
    assert "http://" not in html.replace('xmlns="http://www.w3.org/2000/svg"', "") \
        and "https://" not in html
    js = c.get("/static/app.js").get_data(as_text=True)
    assert "fetch(" in js and "https://" not in js
    csp = c.get("/").headers["Content-Security-Policy"]
    assert "default-src 'self'" in csp and "frame-ancestors 'none'" in csp
