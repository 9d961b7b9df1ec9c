#!/usr/bin/env python3
"""Screenshots of plim web's main views into docs/img/ (web-*.png), for
docs/commissioning.md: plim-sensor on its simulated axis over Modbus RTU
(a socat pty pair, address 5) for the live reading, the configuration and
the scan; on camera frames drawn by plim render (the tape 14 px off the
centre line, at 1.2 degrees) over Modbus TCP for the snapshot and the
alignment;
``plim web`` on a free loopback port, Debian's headless chromium.

    .venv/bin/python tools/web_screenshots.py [--out docs/img]

The stand-off gauge needs the lens's focal length in pixels: the views are
taken with --focal-px 2667 (an 8 mm lens over 3 um pixels, an example; give
your own to plim web).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "integration"))

from sensor_harness import PtyPair, Sensor  # noqa: E402
from web_harness import Web, chromium, have_browser  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"))
    args = ap.parse_args(argv)
    why = have_browser()
    if why:
        print(f"web_screenshots: {why}", file=sys.stderr)
        return 1
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="plim-web-shots-"))
    pair = PtyPair(tmp)  # Modbus RTU, as on a bus: the sensor at address 5
    sensor = Sensor(["--port", pair.a, "--parity", "N", "--slave", "5", "--source",
                     "sim:start_mm=1000,amp_mm=50,period_s=20"])
    web = driver = None
    try:
        web = Web(pair.b, "--parity", "N", "--slave", "5", "--focal-px", "2667")
        driver = chromium(width=1280, height=1000)
        driver.get(web.url)
        wait = WebDriverWait(driver, 60)
        wait.until(lambda d: d.execute_script("return document.body.dataset.ready === '1'"))
        # a chart with some history
        wait.until(lambda d: d.execute_script("return window.plimState.history.length") >= 60)
        shots = []

        # the header and the messages stay in place, out of the sections' pictures
        driver.execute_script("document.querySelector('header').style.position = 'static';"
                              "document.getElementById('message').style.position = 'static';")

        def shot(section: str, name: str) -> None:
            el = driver.find_element(By.ID, section)
            driver.execute_script("arguments[0].scrollIntoView(true);", el)
            el.screenshot(str(out / name))
            shots.append(name)

        shot("live", "web-live.png")
        field = driver.find_element(By.ID, "cfg-hold_ms")
        field.clear()
        field.send_keys("10001")  # an entry out of range, as the page marks it
        driver.find_element(By.ID, "config-write").click()
        wait.until(lambda d: d.find_element(By.ID, "config-result").text.startswith("nothing"))
        shot("config", "web-config.png")
        driver.find_element(By.ID, "scan-slaves").clear()
        driver.find_element(By.ID, "scan-slaves").send_keys("1-8")
        driver.find_element(By.ID, "scan-baud").clear()
        driver.find_element(By.ID, "scan-baud").send_keys("19200,9600")
        driver.find_element(By.ID, "scan-parity").clear()
        driver.find_element(By.ID, "scan-parity").send_keys("N")
        driver.find_element(By.ID, "scan-start").click()
        wait.until(lambda d: d.find_element(By.ID, "scan-at").text.startswith("done"))
        shot("scan", "web-scan.png")
        driver.quit()
        driver = None
        shots += frames_views(out, tmp)
        print("web_screenshots: " + ", ".join(str(out / s) for s in shots))
        return 0
    finally:
        if driver is not None:
            driver.quit()
        if web is not None:
            web.stop()
        sensor.stop()
        pair.close()
        shutil.rmtree(tmp, ignore_errors=True)


def frames_views(out: Path, tmp: Path) -> list:
    """The snapshot and alignment views of a sensor reading camera frames."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    frames = tmp / "frames"
    subprocess.run([str(ROOT / ".venv" / "bin" / "plim"), "render", "--frames", "-o", str(frames),
                    "--count", "8", "--seed", "3", "--nominal", "--width", "1024",
                    "--height", "160", "--lateral-px", "14", "--angle-deg", "1.2",
                    "--position-mm", "1000", "--trajectory", "sine"],
                   check=True, stdout=subprocess.DEVNULL)
    sensor = Sensor(["--tcp", "127.0.0.1:0", "--source", f"frames:{frames}", "--rate", "10"])
    web = driver = None
    try:
        web = Web(f"tcp:127.0.0.1:{sensor.port}", "--focal-px", "2667", "--frame-height", "160")
        driver = chromium(width=1280, height=1000)
        driver.get(web.url)
        wait = WebDriverWait(driver, 60)
        wait.until(lambda d: d.execute_script("return document.body.dataset.ready === '1'"))
        wait.until(lambda d: d.execute_script("return window.plimState.history.length") >= 8)
        driver.execute_script("document.querySelector('header').style.position = 'static';")
        driver.find_element(By.ID, "snap-take").click()
        wait.until(lambda d: d.execute_script(
            "return (window.plimState.snapshot && window.plimState.snapshot.valid) || "
            "!document.getElementById('snap-none').hidden"))
        for section, name in (("snapshot", "web-snapshot.png"), ("align", "web-alignment.png")):
            el = driver.find_element(By.ID, section)
            driver.execute_script("arguments[0].scrollIntoView(true);", el)
            el.screenshot(str(out / name))
        return ["web-snapshot.png", "web-alignment.png"]
    finally:
        if driver is not None:
            driver.quit()
        if web is not None:
            web.stop()
        sensor.stop()


if __name__ == "__main__":
    sys.exit(main())
