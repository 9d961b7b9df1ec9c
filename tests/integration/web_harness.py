"""Run ``plim web`` and a headless chromium (Debian's, with its driver)
for the browser tests and tools/web_screenshots.py."""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import List, Optional

ROOT = Path(__file__).resolve().parents[2]
PLIM = ROOT / ".venv" / "bin" / "plim"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


def have_browser() -> Optional[str]:
    """Why the browser tests cannot run here, or None."""
    for path, pkg in ((CHROMIUM, "chromium"), (CHROMEDRIVER, "chromium-driver")):
        if not os.path.exists(path):
            return f"{path} missing (Debian package {pkg}; make installs it)"
    return None


class Web:
    """One ``plim web TARGET`` process on a free loopback port."""

    def __init__(self, target: str, *extra: str, timeout: float = 30.0):
        self.proc = subprocess.Popen(
            [str(PLIM), "web", target, "--listen", "127.0.0.1:0", *extra],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True)
        self.lines: List[str] = []
        q: "queue.Queue[Optional[str]]" = queue.Queue()

        def pump():
            for line in self.proc.stderr:
                q.put(line.rstrip("\n"))
            q.put(None)

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = q.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                line = ""
            if line is None or time.monotonic() > deadline:
                self.stop()
                raise AssertionError("plim web did not start; it said:\n" + "\n".join(self.lines))
            self.lines.append(line)
            m = re.search(r"the page is at (http://\S+/)", line)
            if m:
                self.url = m.group(1)
                break

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def chromium(download_dir: Optional[str] = None, width: int = 1280, height: int = 1800):
    """A headless chromium driven by selenium (no sandbox: the tests run as root)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--no-first-run",
              "--disable-background-networking", "--disable-extensions"):
        opts.add_argument(a)
    if download_dir:
        opts.add_experimental_option("prefs", {
            "download.default_directory": download_dir, "download.prompt_for_download": False,
            "safebrowsing.enabled": False})
    driver = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    if download_dir:
        driver.execute_cdp_cmd("Page.setDownloadBehavior",
                               {"behavior": "allow", "downloadPath": download_dir})
    return driver
