"""plim web's server (plim.webapp) against the real plim-sensor, through
Flask's test client: every value is checked before anything is written,
cross-site writes are refused (Origin, session token, JSON body, Host), no
GET changes anything, the sensor's write lock applies, and an outside master
(a separate pymodbus client) sees what was written and what was not."""

from __future__ import annotations

import json
import subprocess
import time

import pytest

pytest.importorskip("flask")
pytest.importorskip("pymodbus")

from plim import registers as R  # noqa: E402
from plim import webapp  # noqa: E402

from sensor_harness import ROOT, PtyPair, Sensor, tcp_client, wait_frames  # noqa: E402

REG = R.BY_NAME
SIM = "sim:start_mm=500,amp_mm=0,cnr=100"
ORIGIN = "http://localhost"   # the test client's own origin


def reg(client, name):
    r = REG[name]
    words = client.read_holding_registers(r.addr, count=r.words, device_id=1).registers
    v = 0
    for w in words:
        v = (v << 16) | w
    return v - (1 << 16 * r.words) if r.signed and v >> (16 * r.words - 1) else v


def unsaved(client) -> bool:
    return bool(reg(client, "status") & R.STATUS_UNSAVED)


@pytest.fixture
def rig():
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM])
    outside = tcp_client(sensor.port)
    link = webapp.Link(f"tcp:127.0.0.1:{sensor.port}", timeout=2.0)
    app = webapp.create_app(link)
    web = app.test_client()
    try:
        wait_frames(outside, 3)
        yield app, web, outside
    finally:
        link.close()
        outside.close()
        sensor.stop()


def page_token(web) -> str:
    html = web.get("/").get_data(as_text=True)
    return html.split('name="plim-token" content="', 1)[1].split('"', 1)[0]


def post(web, path, body, *, token=None, origin=ORIGIN, content_type="application/json"):
    headers = {}
    if origin is not None:
        headers["Origin"] = origin
    if token is not None:
        headers["X-PLIM-Token"] = token
    data = json.dumps(body) if content_type == "application/json" else body
    return web.post(path, data=data, headers=headers, content_type=content_type)


def test_a_valid_write_is_written_and_an_outside_master_reads_it_back(rig):
    app, web, outside = rig
    token = page_token(web)
    assert reg(outside, "hold_ms") == 0 and not unsaved(outside)
    r = post(web, "/api/config", {"values": {"hold_ms": "250", "parity": "odd",
                                             "baud": "9600"}}, token=token)
    assert r.status_code == 200, r.get_json()
    assert r.get_json()["written"] == {"hold_ms": "250", "parity": "odd", "baud": "9600"}
    assert (reg(outside, "hold_ms"), reg(outside, "parity"), reg(outside, "baud")) == (250, 1, 96)
    assert unsaved(outside)
    assert r.get_json()["text"]["hold_ms"] == "250"   # read back by the server too


@pytest.mark.parametrize("values, bad", [
    ({"hold_ms": "10001"}, "hold_ms"),                      # above its range
    ({"hold_ms": "-1"}, "hold_ms"),
    ({"min_bits": "15", "hold_ms": "200"}, "min_bits"),     # one bad: nothing written
    ({"baud": "19300"}, "baud"),                            # not one of its values
    ({"parity": "maybe"}, "parity"),
    ({"hold_ms": "2.5"}, "hold_ms"),                        # not an integer
    ({"hold_ms": True}, "hold_ms"),
    ({"position": "1"}, "position"),                        # read-only
    ({"command": "21334"}, "command"),                      # a command, not configuration
    ({"hodl_ms": "1"}, "hodl_ms"),                          # no such register
])
def test_a_bad_value_is_refused_before_anything_is_sent(rig, values, bad):
    app, web, outside = rig
    token = page_token(web)
    before = [reg(outside, r.name) for r in R.REGISTERS if r.access == "rw"]
    requests = reg(outside, "requests")
    r = post(web, "/api/config", {"values": values}, token=token)
    assert r.status_code == 400
    assert bad in r.get_json()["errors"], r.get_json()
    assert r.get_json()["error"].startswith("nothing written")
    # the server sent the sensor nothing: its request counter moved only by
    # this outside master's own reads (one per register above, and this one)
    assert reg(outside, "requests") == requests + 1
    assert [reg(outside, r.name) for r in R.REGISTERS if r.access == "rw"] == before
    assert not unsaved(outside)


@pytest.mark.parametrize("how", ["no origin", "other origin", "other port", "no token",
                                 "wrong token", "not json", "form"])
def test_a_cross_site_write_is_refused_and_changes_nothing(rig, how):
    app, web, outside = rig
    token = page_token(web)
    body = {"values": {"hold_ms": "777"}}
    if how == "no origin":
        r = post(web, "/api/config", body, token=token, origin=None)
    elif how == "other origin":
        r = post(web, "/api/config", body, token=token, origin="http://evil.example")
    elif how == "other port":
        r = post(web, "/api/config", body, token=token, origin="http://localhost:9999")
    elif how == "no token":
        r = post(web, "/api/config", body)
    elif how == "wrong token":
        r = post(web, "/api/config", body, token=token[:-1] + ("A" if token[-1] != "A" else "B"))
    elif how == "not json":
        r = post(web, "/api/config", json.dumps(body), token=token, content_type="text/plain")
    else:  # what an HTML form of another page sends: no token header
        r = post(web, "/api/config", "values=hold_ms%3D777", origin="null",
                 content_type="application/x-www-form-urlencoded")
    assert r.status_code in (403, 415), (how, r.status_code, r.get_data(as_text=True))
    assert "refused" in r.get_json()["error"] or "JSON" in r.get_json()["error"]
    assert reg(outside, "hold_ms") == 0 and not unsaved(outside)
    for path, b in (("/api/command", {"name": "defaults"}), ("/api/preset", {}),
                    ("/api/scan", {}), ("/api/snapshot", {}), ("/api/restore", {"text": ""}),
                    ("/api/manifest", {"text": ""}), ("/api/connect", {"slave": 2})):
        assert post(web, path, b, origin="http://evil.example", token=token).status_code == 403
    assert app.extensions["plim"]["writes"] == 0


def test_a_token_of_another_session_is_refused(rig):
    app, web, outside = rig
    other = app.test_client()
    theirs = page_token(other)
    page_token(web)
    r = post(web, "/api/config", {"values": {"hold_ms": "5"}}, token=theirs)
    assert r.status_code == 403
    assert reg(outside, "hold_ms") == 0


def test_no_get_changes_anything(rig):
    app, web, outside = rig
    token = page_token(web)
    for path in ("/", "/api/info", "/api/reading", "/api/config", "/api/backup",
                 "/api/scan", "/static/app.js", "/static/style.css",
                 "/api/config?values=hold_ms%3D5", "/api/command?name=defaults"):
        r = web.get(path)
        assert r.status_code in (200, 404, 405), (path, r.status_code)
    assert not unsaved(outside) and reg(outside, "hold_ms") == 0
    # writes are POST only, with the token
    assert web.put("/api/config", headers={"Origin": ORIGIN, "X-PLIM-Token": token}) \
        .status_code == 405


def test_a_host_that_is_not_loopback_is_refused(rig):
    app, web, outside = rig
    r = web.get("/api/reading", headers={"Host": "rebound.example:8080"})
    assert r.status_code == 403
    assert web.get("/api/reading", headers={"Host": "127.0.0.1:8080"}).status_code == 200
    assert web.get("/api/reading", headers={"Host": "[::1]:8080"}).status_code == 200


def test_the_write_lock_of_the_sensor_applies(rig):
    app, web, outside = rig
    token = page_token(web)
    assert post(web, "/api/config", {"values": {"write_lock": "on"}}, token=token) \
        .status_code == 200
    assert post(web, "/api/command", {"name": "lock"}, token=token).status_code == 200
    assert reg(outside, "status") & R.STATUS_LOCKED
    r = post(web, "/api/config", {"values": {"hold_ms": "300"}}, token=token)
    assert r.status_code == 409
    assert "exception 01" in r.get_json()["error"] and "write-protected" in r.get_json()["error"]
    assert reg(outside, "hold_ms") == 0
    assert post(web, "/api/command", {"name": "unlock"}, token=token).status_code == 200
    assert post(web, "/api/config", {"values": {"hold_ms": "300"}}, token=token) \
        .status_code == 200
    assert reg(outside, "hold_ms") == 300


def test_backup_and_restore_round_trip(rig):
    app, web, outside = rig
    token = page_token(web)
    assert post(web, "/api/config", {"values": {"hold_ms": "123", "offset": "-4500"}},
                token=token).status_code == 200
    r = web.get("/api/backup")
    assert r.status_code == 200 and "attachment" in r.headers["Content-Disposition"]
    text = r.get_data(as_text=True)
    assert "hold_ms=123" in text and "offset=-4500" in text
    # each line's comment is its register's first sentence, whole
    baud = [line for line in text.splitlines() if line.startswith("baud=")]
    assert len(baud) == 1 and baud[0].endswith("# baud: Baud rate / 100 (1200 .. 115200)"), baud
    assert post(web, "/api/command", {"name": "defaults"}, token=token).status_code == 200
    assert (reg(outside, "hold_ms"), reg(outside, "offset")) == (0, 0)
    r = post(web, "/api/restore", {"name": "backup.txt", "text": text}, token=token)
    assert r.status_code == 200, r.get_json()
    assert (reg(outside, "hold_ms"), reg(outside, "offset")) == (123, -4500)
    # a file with one bad line writes nothing
    bad = text.replace("hold_ms=123", "hold_ms=99999")
    assert post(web, "/api/command", {"name": "defaults"}, token=token).status_code == 200
    r = post(web, "/api/restore", {"name": "bad.txt", "text": bad}, token=token)
    assert r.status_code == 400 and "bad.txt: line" in r.get_json()["error"]
    assert (reg(outside, "hold_ms"), reg(outside, "offset")) == (0, 0)


def test_a_tape_manifest_sets_the_tape(rig):
    app, web, outside = rig
    token = page_token(web)
    manifest = {"family": 16, "id": 0, "pitch_mm": 0.5}
    r = post(web, "/api/manifest", {"name": "tape.json", "text": json.dumps(manifest)},
             token=token)
    assert r.status_code == 200, r.get_json()
    assert (reg(outside, "tape_degree"), reg(outside, "tape_id"), reg(outside, "pitch")) \
        == (16, 0, 500)
    for bad, says in (({"family": 16, "id": 0, "pitch": 1}, "unknown field"),
                      ({"family": 16, "id": 0}, "no pitch"),
                      ({"family": 16, "id": 0, "pitch_um": 5}, "pitch")):
        r = post(web, "/api/manifest", {"name": "t.json", "text": json.dumps(bad)}, token=token)
        assert r.status_code == 400 and says in r.get_json()["error"], r.get_json()
        assert reg(outside, "pitch") == 500
    r = post(web, "/api/manifest", {"text": '{"family": 16, "family": 8}'}, token=token)
    assert r.status_code == 400 and "twice" in r.get_json()["error"]


def test_a_password_is_asked_once_per_session(rig):
    app, web, outside = rig
    papp = webapp.create_app(app.extensions["plim"]["link"], password="s3cret",
                             loopback_only=False)
    c = papp.test_client()
    assert c.get("/api/reading").status_code == 401
    assert "password" in c.get("/").get_data(as_text=True)
    assert "password" in c.get("/login").get_data(as_text=True)
    assert c.post("/login", data={"password": "guess"},
                  headers={"Origin": ORIGIN}).status_code == 403
    assert c.post("/login", data={"password": "s3cret"},
                  headers={"Origin": "http://evil.example"}).status_code == 403
    assert c.post("/login", data={"password": "s3cret"},
                  headers={"Origin": ORIGIN}).status_code == 303
    assert c.get("/api/reading").status_code == 200
    # beyond loopback any Host is served, but only to a session that logged in
    assert papp.test_client().get("/api/reading",
                                  headers={"Host": "192.0.2.1:8080"}).status_code == 401


def test_the_reading_over_rtu(tmp_path):
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--source", SIM])
    link = webapp.Link(pair.b, parity="N", timeout=1.0)
    try:
        web = webapp.create_app(link).test_client()
        r = web.get("/api/reading").get_json()
        assert r["valid"] and abs(r["position"] - 500.0) < 0.05, r
        assert web.get("/api/info").get_json()["settings"]["active_parity"] == 0
        token = page_token(web)
        assert post(web, "/api/config", {"values": {"hold_ms": "42"}}, token=token) \
            .get_json()["text"]["hold_ms"] == "42"
    finally:
        link.close()
        sensor.stop()
        pair.close()


def test_a_connection_the_sensor_closed_when_idle_is_opened_again_without_an_error():
    """plim-sensor closes a TCP client that sent no request for --tcp-idle-s
    (here 1 s; 120 s by default). The page's next request after that, a poll,
    a write or a snapshot, is answered all the same, on a new connection; a
    sensor that is gone is still reported (one retry, not more)."""
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", SIM, "--tcp-idle-s", "1"])
    link = webapp.Link(f"tcp:127.0.0.1:{sensor.port}", timeout=2.0)
    web = webapp.create_app(link).test_client()
    token = page_token(web)
    peers = []
    try:
        for k in range(1, 6):
            if k == 4:  # a snapshot: a write of the command, then its block read
                r = post(web, "/api/snapshot", {}, token=token)
                assert r.status_code == 200, r.get_json()
                assert r.get_json()["valid"] and r.get_json()["n"] > 0, r.get_json()["status"]
            elif k == 2:  # a write, then the server's read back
                r = post(web, "/api/config", {"values": {"hold_ms": "77"}}, token=token)
                assert r.status_code == 200, r.get_json()
                assert r.get_json()["raw"]["hold_ms"] == 77
            elif k == 3:
                r = web.get("/api/config")
                assert r.status_code == 200, r.get_json()
                assert r.get_json()["raw"]["hold_ms"] == 77
            else:
                r = web.get("/api/reading")
                assert r.status_code == 200, r.get_json()
                assert r.get_json()["valid"] and abs(r.get_json()["position"] - 500.0) < 0.05
            if k == 5:
                break
            # the event: the sensor says it closed the page's connection (the
            # only one), idle; the next request finds it closed
            line = sensor.wait_for(r"TCP: closed \S+: idle longer than the idle timeout "
                                   rf"\({k} so far\)", timeout=30)
            peers.append(line.split("closed ", 1)[1].split(":")[1])
        assert len(set(peers)) == 4, sensor.lines   # each time a new connection was made
    finally:
        assert sensor.stop() == 0
    # the sensor gone: the kept connection is lost, and opening it again is refused
    r = web.get("/api/reading")
    link.close()
    assert r.status_code == 502 and "connection refused" in r.get_json()["error"], r.get_json()


def test_beyond_loopback_needs_a_password(tmp_path):
    plim = ROOT / ".venv" / "bin" / "plim"
    r = subprocess.run([str(plim), "web", "tcp:127.0.0.1:1", "--listen", "0.0.0.0:0"],
                       capture_output=True, text=True, timeout=60,
                       env={"PATH": "/usr/bin:/bin"})
    assert r.returncode == 2
    assert "beyond loopback: give a password" in r.stderr


def test_the_bus_scan_finds_the_sensor_and_the_page_can_use_it(tmp_path):
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "5", "--source", SIM])
    link = webapp.Link(pair.b, parity="N", slave=1, timeout=0.3)
    try:
        app = webapp.create_app(link)
        web = app.test_client()
        token = page_token(web)
        assert web.get("/api/reading").status_code == 502   # nothing at address 1
        r = post(web, "/api/scan", {"baud": "19200", "parity": "N", "slaves": "1-12",
                                    "timeout": 0.05}, token=token)
        assert r.status_code == 200 and r.get_json()["total"] == 12
        state = r.get_json()
        # the link is the scan's meanwhile (11 addresses without a reply take
        # at least 0.55 s): a reading is refused as busy
        busy = web.get("/api/reading")
        assert busy.status_code == 503 and "bus scan" in busy.get_json()["error"], (busy.get_json(), web.get("/api/scan").get_json())
        deadline = time.monotonic() + 120
        while state["running"]:
            assert time.monotonic() < deadline, state
            time.sleep(0.1)
            state = web.get("/api/scan").get_json()
        assert [f["line"] for f in state["found"]] == \
            [f"slave=5 baud=19200 parity=N stop=1 map_version={R.MAP_VERSION}"]
        assert state["done"] == 12
        found = state["found"][0]
        r = post(web, "/api/connect", {"slave": int(found["slave"]), "baud": int(found["baud"]),
                                       "parity": found["parity"]}, token=token)
        assert r.status_code == 200 and r.get_json()["link"].startswith("slave 5 on ")
        assert web.get("/api/reading").get_json()["active_slave"] == 5
        assert post(web, "/api/scan", {"slaves": "0-3"}, token=token).status_code == 400
    finally:
        link.close()
        sensor.stop()
        pair.close()


def test_without_plim_snapshot_the_page_is_told_there_is_none(rig, monkeypatch):
    import sys

    app, web, outside = rig
    token = page_token(web)
    import plim

    monkeypatch.setitem(sys.modules, "plim.snapshot", None)   # import fails
    monkeypatch.delattr(plim, "snapshot", raising=False)     # (once imported, if it was)
    r = post(web, "/api/snapshot", {}, token=token)
    assert r.status_code == 404
    assert r.get_json()["error"] == "snapshot not available on this sensor"
    assert web.get("/api/snapshot").status_code == 405        # a POST: it asks the sensor


def test_a_snapshot_comes_from_the_sensor_and_its_write_protection_applies(rig):
    app, web, outside = rig
    token = page_token(web)
    r = post(web, "/api/snapshot", {}, token=token)
    assert r.status_code == 200, r.get_json()
    s = r.get_json()
    for key in ("frame", "t_us", "status", "error_code", "valid", "position_mm", "n",
                "decimation", "profile", "edges", "cells", "grid", "window", "evidence",
                "thumbnail", "band"):
        assert key in s, key
    assert s["valid"] and abs(s["position_mm"] - 500.0) < 0.05, s["position_mm"]
    assert len(s["cells"]) > 100 and s["thumbnail"] is None
    # a request for a snapshot is a command: refused while locked
    assert post(web, "/api/config", {"values": {"write_lock": "on"}}, token=token) \
        .status_code == 200
    assert post(web, "/api/command", {"name": "lock"}, token=token).status_code == 200
    r = post(web, "/api/snapshot", {}, token=token)
    assert r.status_code == 409 and "write-protected" in r.get_json()["error"], r.get_json()
