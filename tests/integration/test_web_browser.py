"""plim web in a real browser (Debian's headless chromium, driven by
selenium) against ``plim web`` and the real plim-sensor on its simulated
axis over Modbus TCP. An outside master (a separate pymodbus client) checks
on the sensor itself what the page wrote and what it did not."""

from __future__ import annotations

import functools
import http.server
import json
import re
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("selenium")
pytest.importorskip("flask")

from plim import registers as R  # noqa: E402

from sensor_harness import PtyPair, Sensor, tcp_client, wait_frames  # noqa: E402
from web_harness import Web, chromium, have_browser  # noqa: E402

if have_browser():
    pytest.skip(have_browser(), allow_module_level=True)

from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

REG = R.BY_NAME
WAIT = 60  # s: wide, the machine is shared
SIM = "sim:start_mm=1000,amp_mm=50,period_s=10"
RATE = 100.0  # plim-sensor's --rate default, frames per second


def reg(client, name):
    r = REG[name]
    words = client.read_holding_registers(r.addr, count=r.words, device_id=1).registers
    v = 0
    for w in words:
        v = (v << 16) | w
    return v - (1 << 16 * r.words) if r.signed and v >> (16 * r.words - 1) else v


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    downloads = tmp_path_factory.mktemp("downloads")
    # the outside master may be idle for long on a loaded machine
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--tcp-idle-s", "0", "--source", SIM])
    outside = tcp_client(sensor.port, timeout=2.0)
    web = driver = None
    try:
        wait_frames(outside, 3)
        web = Web(f"tcp:127.0.0.1:{sensor.port}", "--focal-px", "2500")
        driver = chromium(str(downloads))
        driver.get(web.url)
        WebDriverWait(driver, WAIT).until(
            lambda d: d.execute_script("return document.body.dataset.ready === '1'"))
        yield {"driver": driver, "web": web, "outside": outside, "downloads": Path(downloads),
               "sensor": sensor}
    finally:
        if driver is not None:
            driver.quit()
        if web is not None:
            web.stop()
        outside.close()
        sensor.stop()


def text(driver, id_):
    return driver.find_element(By.ID, id_).text


def until(driver, what, timeout=WAIT):
    return WebDriverWait(driver, timeout).until(lambda d: what(d))


def set_field(driver, name, value):
    f = driver.find_element(By.ID, "cfg-" + name)
    f.clear()
    f.send_keys(value)


def test_the_page_loads_and_the_position_updates(rig):
    d, outside = rig["driver"], rig["outside"]
    assert "plim web" in d.title
    first = until(d, lambda d: re.fullmatch(r"-?\d+\.\d{3}", text(d, "r-position"))
                  and (text(d, "r-position"), int(text(d, "r-frame"))))
    later = until(d, lambda d: re.fullmatch(r"-?\d+\.\d{3}", text(d, "r-position"))
                  and int(text(d, "r-frame")) > first[1] + 10
                  and text(d, "r-position") != first[0] and text(d, "r-position"))
    # the simulated axis runs 1000 mm +- 50 mm
    assert 949.0 < float(later) < 1051.0
    assert "on" in d.find_element(By.ID, "bit-valid").get_attribute("class")
    assert int(text(d, "r-quality")) > 0
    # the chart gets a point from each poll
    until(d, lambda d: d.execute_script("return window.plimState.history.length") > 5)
    # the alignment gauges: pixels per bit inside 2.5..12, and the stand-off
    # it implies for a 2500 px focal length at the 1 mm pitch
    ppb, standoff, inside = d.execute_script(
        "return [window.plimState.reading.ppb,"
        " document.querySelector('#gauge-standoff .value').textContent,"
        " document.getElementById('gauge-ppb').dataset.inside]")
    assert 4.5 < ppb < 5.5 and inside == "true"
    assert standoff.endswith(" mm")
    assert abs(float(standoff[:-3]) - 2500 * 1.0 / ppb) < 0.006   # shown to 0.01 mm


def test_the_profile_plot_shows_the_bars_of_a_real_snapshot(rig):
    from plim import sequence as sq
    from plim import simaxis

    d = rig["driver"]
    params = simaxis.parse_spec(SIM.split(":", 1)[1])
    s = None
    for _ in range(5):  # a snapshot of a frame with a valid reading
        before = d.execute_script("return (window.plimState.snapshot || {}).snap_seq")
        d.find_element(By.ID, "snap-take").click()
        s = until(d, lambda d: d.execute_script(
            "const s = window.plimState.snapshot;"
            "return s && s.snap_seq !== arguments[0] ? s : null", before))
        if s["valid"]:
            break
    assert s["valid"], s["status"]
    # the plot holds one bar per cell of that snapshot, where the cell is
    bars = d.execute_script(  # one request for every bar's attributes
        "return [...document.querySelectorAll('#snap-plot rect.bar')].map(r => ({"
        "x0: r.dataset.x0, x1: r.dataset.x1, bit: r.dataset.bit, x: r.getAttribute('x'),"
        "cls: r.getAttribute('class')}))")
    cells = s["cells"]
    assert len(cells) > 100 and len(bars) == len(cells)   # 1024 px at 5 px per bit
    for bar, c in zip(bars, cells):
        assert float(bar["x0"]) == pytest.approx(c["x0"])
        assert float(bar["x1"]) == pytest.approx(c["x1"])
        assert int(bar["bit"]) == c["bit"]
        assert float(bar["x"]) == pytest.approx(c["x0"] / s["n"] * 1000, abs=0.01)
        cls = bar["cls"].split()
        assert ("b1" if c["bit"] else "b0") in cls
        assert ("erased" in cls) == bool(c["erased"]) and ("error" in cls) == bool(c["error"])
    points = d.find_element(By.CSS_SELECTOR, "#snap-plot polyline.profile") \
        .get_attribute("points").split()
    assert len(points) == len(s["profile"]) == s["n"] // s["decimation"]
    # and the snapshot is a real one: the bars are the tape's bits where the
    # window says, and the reading is its frame's on the simulated axis
    tape = sq.Sequence(16, ident=0).window(s["window"]["offset"], len(cells))
    read = [(c["bit"], int(tape[i])) for i, c in enumerate(cells) if not c["erased"]]
    assert len(read) > 100 and all(b == t for b, t in read)
    truth = simaxis.true_position_mm(s["frame"], RATE, params)
    assert abs(s["position_mm"] - truth) < 0.05, (s["position_mm"], truth)
    assert str(s["frame"]) in text(d, "snap-meta")


def test_an_out_of_range_value_is_refused_in_the_page_and_nothing_is_written(rig):
    d, outside = rig["driver"], rig["outside"]
    before = reg(outside, "hold_ms")
    posts = d.execute_script("return window.plimState.posts")
    set_field(d, "hold_ms", "10001")
    # the page marks it at once
    until(d, lambda d: "out of range 0..10000" in text(d, "err-hold_ms"))
    d.find_element(By.ID, "config-write").click()
    until(d, lambda d: text(d, "config-result").startswith("nothing written"))
    assert "hold_ms=10001 is out of range 0..10000 ms" in text(d, "config-result")
    assert d.execute_script("return window.plimState.posts") == posts   # nothing sent
    assert reg(outside, "hold_ms") == before
    assert not reg(outside, "status") & R.STATUS_UNSAVED
    d.find_element(By.ID, "config-reload").click()
    until(d, lambda d: d.find_element(By.ID, "cfg-hold_ms").get_attribute("value") == str(before))


def test_a_valid_change_is_written_and_an_outside_master_reads_it_back(rig):
    d, outside = rig["driver"], rig["outside"]
    value = 1234 if reg(outside, "hold_ms") != 1234 else 4321
    set_field(d, "hold_ms", str(value))
    d.find_element(By.ID, "config-write").click()
    until(d, lambda d: text(d, "config-result").startswith("written"))
    assert text(d, "config-result") == f"written: hold_ms={value}"
    assert reg(outside, "hold_ms") == value
    assert reg(outside, "status") & R.STATUS_UNSAVED
    until(d, lambda d: text(d, "cur-hold_ms") == str(value))


def test_backup_and_restore_round_trip(rig):
    d, outside, downloads = rig["driver"], rig["outside"], rig["downloads"]
    for f in downloads.iterdir():
        f.unlink()
    kept = reg(outside, "hold_ms")
    d.find_element(By.ID, "backup").click()
    files = until(d, lambda d: [f for f in downloads.glob("plim-config-*.txt")
                                if f.stat().st_size > 0])
    backup = files[0].read_text()
    assert f"hold_ms={kept} " in backup and "map_version=" in backup
    # change it, then restore the file: the value comes back, on the sensor
    set_field(d, "hold_ms", str(kept + 1))
    d.find_element(By.ID, "config-write").click()
    until(d, lambda d: text(d, "config-result") == f"written: hold_ms={kept + 1}")
    assert reg(outside, "hold_ms") == kept + 1
    d.find_element(By.ID, "restore-file").send_keys(str(files[0]))
    d.find_element(By.ID, "restore").click()
    until(d, lambda d: text(d, "files-result").startswith("restored"))
    assert reg(outside, "hold_ms") == kept
    until(d, lambda d: text(d, "cur-hold_ms") == str(kept))


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def test_a_write_posted_from_a_page_of_another_origin_is_refused(rig, tmp_path):
    d, outside, web = rig["driver"], rig["outside"], rig["web"]
    before = reg(outside, "hold_ms")
    target = web.url + "api/config"
    evil = 4000 + before % 1000 + 1
    (tmp_path / "form.html").write_text(f"""<!DOCTYPE html><html><body>
<form id="f" method="post" action="{target}" enctype="text/plain">
<input type="hidden" name='{{"values": {{"hold_ms": "{evil}"}}, "x": "' value='"}}'>
</form><script>document.getElementById("f").submit();</script></body></html>""")
    (tmp_path / "fetch.html").write_text(f"""<!DOCTYPE html><html><body><script>
fetch({json.dumps(target)}, {{method: "POST", mode: "no-cors", credentials: "include",
  headers: {{"Content-Type": "text/plain"}}, body: JSON.stringify({{values: {{hold_ms: "{evil}"}}}})}})
  .then(() => {{ document.title = "sent"; }}, () => {{ document.title = "failed"; }});
</script></body></html>""")
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_Quiet, directory=str(tmp_path)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    other = f"http://127.0.0.1:{server.server_address[1]}/"
    try:
        d.get(other + "fetch.html")
        until(d, lambda d: d.title in ("sent", "failed"))
        d.get(other + "form.html")
        # the form lands on plim web's answer
        until(d, lambda d: d.current_url.startswith(web.url)
              and "cross-site request refused" in d.find_element(By.TAG_NAME, "body").text)
        assert f"Origin {other.rstrip('/')} is not this server" in \
            d.find_element(By.TAG_NAME, "body").text
        assert reg(outside, "hold_ms") == before
    finally:
        server.shutdown()
        server.server_close()
        d.get(web.url)
        until(d, lambda d: d.execute_script("return document.body.dataset.ready === '1'"))


def test_the_password_is_given_through_the_login_form_and_the_page_then_writes(rig, tmp_path):
    # the browser's own form post (a navigation, with the page's referrer
    # policy) must carry an Origin the server takes
    outside, sensor = rig["outside"], rig["sensor"]
    pw = tmp_path / "pw"
    pw.write_text("s3cret word\n")
    web = Web(f"tcp:127.0.0.1:{sensor.port}", "--password-file", str(pw))
    d = None
    try:
        d = chromium()
        d.get(web.url)
        until(d, lambda d: d.find_elements(By.CSS_SELECTOR, "input[type=password]"))
        d.find_element(By.CSS_SELECTOR, "input[type=password]").send_keys("guess")
        d.find_element(By.CSS_SELECTOR, "form").submit()
        until(d, lambda d: d.find_element(By.TAG_NAME, "body").text.strip() != ""
              and not d.find_elements(By.CSS_SELECTOR, "input[type=password]"))
        assert d.find_element(By.TAG_NAME, "body").text.strip() == "wrong password"
        d.get(web.url)
        until(d, lambda d: d.find_elements(By.CSS_SELECTOR, "input[type=password]"))
        d.find_element(By.CSS_SELECTOR, "input[type=password]").send_keys("s3cret word")
        d.find_element(By.CSS_SELECTOR, "form").submit()
        until(d, lambda d: d.execute_script("return document.body.dataset.ready === '1'"))
        value = 3000 + reg(outside, "hold_ms") % 1000 + 7
        set_field(d, "hold_ms", str(value))
        d.find_element(By.ID, "config-write").click()
        until(d, lambda d: text(d, "config-result").startswith("written"))
        assert reg(outside, "hold_ms") == value
    finally:
        if d is not None:
            d.quit()
        web.stop()


def test_the_bus_scan_finds_a_sensor_the_page_was_not_started_for(tmp_path):
    # plim web started for slave 1, the sensor at address 5 on the line: the
    # page gets no answer, and the scan is how it finds the sensor
    pair = PtyPair(tmp_path)
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "5", "--source", SIM])
    web = d = None
    try:
        web = Web(pair.b, "--parity", "N", "--slave", "1", "--timeout", "0.3")
        d = chromium()
        d.get(web.url)
        until(d, lambda d: text(d, "link").startswith("no sensor"))
        for field, value in (("scan-slaves", "1-8"), ("scan-baud", "19200"),
                             ("scan-parity", "N")):
            d.find_element(By.ID, field).clear()
            d.find_element(By.ID, field).send_keys(value)
        d.find_element(By.ID, "scan-start").click()
        until(d, lambda d: text(d, "scan-at").startswith("done")
              and d.find_elements(By.CSS_SELECTOR, "#scan-table tr.found"))
        rows = d.find_elements(By.CSS_SELECTOR, "#scan-table tr.found")
        assert [r.find_element(By.TAG_NAME, "td").text for r in rows] == ["5"]
        rows[0].find_element(By.TAG_NAME, "button").click()
        until(d, lambda d: d.execute_script("return document.body.dataset.ready === '1'"))
        assert text(d, "link").startswith("slave 5 on ")
        until(d, lambda d: re.fullmatch(r"-?\d+\.\d{3}", text(d, "r-position")))
    finally:
        if d is not None:
            d.quit()
        if web is not None:
            web.stop()
        sensor.stop()
        pair.close()
