#!/usr/bin/env python3
"""Run every test suite and print one closing line "N passed, N failed".

Suites: each cmocka binary given on the command line (TAP output, a crash or
a missing plan counts as a failure), then pytest over tests/host and
tests/integration (JUnit XML). The exit status is 0 only when nothing failed.

The programs run --jobs at a time (default: one per processor, as nproc
counts them), except those named with --alone (the ones that use every
processor themselves: lint, the fuzz smoke run), which run with nothing
beside them; each program's output is printed whole, in the order given.
pytest then runs in --jobs worker processes (pytest-xdist), each test file
whole in one worker, so that a file's module fixtures are made once and its
tests keep their order; with --jobs 1 it runs without workers. Each suite's
wall time is printed before the closing line.
"""

import argparse
import concurrent.futures
import os
import re
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_cmocka(binary: str):
    """Run one TAP program: (its output, passed, failed, seconds)."""
    t0 = time.monotonic()
    env = dict(os.environ, CMOCKA_MESSAGE_OUTPUT="TAP")
    proc = subprocess.run([binary], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, errors="replace")
    passed = len(re.findall(r"^ok \d+", proc.stdout, re.M))
    failed = len(re.findall(r"^not ok \d+", proc.stdout, re.M))
    plan = re.search(r"^1\.\.(\d+)", proc.stdout, re.M)
    planned = int(plan.group(1)) if plan else passed + failed + 1
    missing = planned - passed - failed  # tests that never reported: a crash
    if proc.returncode != 0 and failed == 0 and missing <= 0:
        missing = 1
    failed += max(0, missing)
    out = proc.stdout + f"{os.path.basename(binary)}: {passed} passed, {failed} failed\n"
    return out, passed, failed, time.monotonic() - t0


def run_programs(binaries, alone, jobs):
    """Every program, `jobs` at a time but those in `alone` by themselves;
    yields (binary, passed, failed, seconds) in the order given, each
    program's output printed whole first."""
    batch = []

    def flush():
        with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs)) as ex:
            for b, (out, p, f, secs) in zip(batch, ex.map(run_cmocka, batch)):
                sys.stdout.write(out)
                sys.stdout.flush()
                yield b, p, f, secs
        batch.clear()

    for b in binaries:
        if b in alone:
            yield from flush()
            batch.append(b)
            yield from flush()
        else:
            batch.append(b)
    yield from flush()


def processors() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_pytest(python: str, build: str, jobs: int):
    xml = os.path.join(build, "pytest.xml")
    if os.path.exists(xml):
        os.remove(xml)
    suites = [d for d in ("tests/host", "tests/integration")
              if os.path.isdir(os.path.join(ROOT, d))]
    workers = ["-n", str(jobs), "--dist", "loadfile"] if jobs > 1 else []
    proc = subprocess.run([python, "-m", "pytest", "-q", "-p", "no:cacheprovider", *workers,
                           f"--junitxml={xml}", *suites], cwd=ROOT)
    if not os.path.exists(xml):
        print("pytest: no report written")
        return 0, 1
    root = ET.parse(xml).getroot()
    total = failed = skipped = 0
    for suite in root.iter("testsuite"):
        total += int(suite.get("tests", 0))
        failed += int(suite.get("failures", 0)) + int(suite.get("errors", 0))
        skipped += int(suite.get("skipped", 0))
    passed = total - failed - skipped
    if proc.returncode not in (0, 1) and failed == 0:
        failed = 1  # interrupted, internal error, or no tests collected
    print(f"pytest: {passed} passed, {failed} failed, {skipped} skipped")
    return passed, failed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--jobs", type=int, default=processors(),
                    help="programs at a time and pytest workers (default: one per processor)")
    ap.add_argument("--alone", action="append", default=[], metavar="PROGRAM",
                    help="a program (also given among the binaries) that runs by itself")
    ap.add_argument("binaries", nargs="*", help="cmocka test binaries and other TAP programs")
    args = ap.parse_args(argv)
    passed = failed = 0
    times = []
    for b, p, f, secs in run_programs(args.binaries, set(args.alone), args.jobs):
        times.append((os.path.basename(b), secs))
        passed, failed = passed + p, failed + f
    t0 = time.monotonic()
    p, f = run_pytest(args.python, args.build, args.jobs)
    times.append(("pytest" if args.jobs <= 1 else f"pytest ({args.jobs} workers)",
                  time.monotonic() - t0))
    passed, failed = passed + p, failed + f
    print("wall time: " + ", ".join(f"{name} {secs:.1f} s" for name, secs in times))
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 and passed > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
