#!/usr/bin/env python3
"""Static analysis of the C code, as TAP: cppcheck, then clang-tidy.

    tools/lint/run_lint.py [--build build] [--jobs 2] [-v]

What is checked: firmware/src and firmware/device (with firmware/include,
reached through the includes) and firmware/board/linux/*.c (the C++ libcamera source is left
out). Configurations: .cppcheck (cppcheck project: include paths, the posix
library, suppressions with their reasons) and .clang-tidy (check set),
plus tools/lint/clang-tidy.supp (clang-tidy findings suppressed, each
matched by check, file and the flagged code, with its reason).

  ok 1 - cppcheck: N files, no finding
  ok 2 - clang-tidy: N files, no finding (K suppressed)

A test fails on any finding (printed as TAP diagnostics, file:line first)
or when the tool does not run. Suppressions that matched nothing are
listed as notes (a fixed finding: delete its line).
"""

import argparse
import concurrent.futures
import glob
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CPPCHECK_ENABLE = "warning,style,performance,portability"
TEMPLATE = "{file}:{line}: {severity} [{id}] {message}"


def sources():
    core = sorted(glob.glob("firmware/src/*.c") + glob.glob("firmware/src/*/*.c") +
                  glob.glob("firmware/device/*.c"))
    board = sorted(glob.glob("firmware/board/linux/*.c"))
    return core, board


def diag(lines):
    return "\n".join("# " + line for line in lines)


def cppcheck(build, jobs):
    exe = shutil.which("cppcheck")
    if not exe:
        return False, "cppcheck: not installed", ["cppcheck not found (make installs it)"]
    cache = os.path.join(build, "lint", "cppcheck")
    os.makedirs(cache, exist_ok=True)
    cmd = [exe, "--project=.cppcheck", "--std=c11", "--enable=" + CPPCHECK_ENABLE,
           "--cppcheck-build-dir=" + cache, "-j", str(jobs), "-q", "--error-exitcode=1",
           "--template=" + TEMPLATE, "-I", os.path.join(build, "gen")]
    p = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True, errors="replace")
    findings = sorted(set(line for line in p.stdout.splitlines() if re.match(r"^\S+:\d+: ", line)))
    other = [line for line in p.stdout.splitlines() if line.strip() and line not in findings]
    core, board = sources()
    n = len(core) + len(board)
    if p.returncode == 0 and not findings:
        return True, "cppcheck: %d files (%s), no finding" % (n, CPPCHECK_ENABLE), []
    why = findings or other or ["exit status %d" % p.returncode]
    return False, "cppcheck: %d finding(s)" % len(findings), ["$ " + " ".join(cmd)] + why


def load_supp():
    path = os.path.join(ROOT, "tools/lint/clang-tidy.supp")
    supp = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            line = line.rstrip("\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            parts = [s.strip() for s in line.split(" | ")]
            if len(parts) != 4:
                raise SystemExit("%s:%d: expected CHECK | FILE | CODE | WHY" % (path, lineno))
            supp.append({"check": parts[0], "file": re.compile(parts[1] + r"$"),
                         "code": re.compile(parts[2]), "why": parts[3], "line": lineno, "used": 0})
    return supp


DIAG = re.compile(r"^(?P<file>/\S+?):(?P<line>\d+):(?P<col>\d+): (?P<sev>warning|error): "
                  r"(?P<msg>.*) \[(?P<checks>[^\]]+)\]$")


def tidy_one(exe, path, flags):
    p = subprocess.run([exe, "-quiet", path, "--", *flags], cwd=ROOT, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True, errors="replace")
    out = []
    lines = p.stdout.splitlines()
    for i, line in enumerate(lines):
        m = DIAG.match(line)
        if m:
            code = lines[i + 1] if i + 1 < len(lines) else ""
            out.append(dict(m.groupdict(), code=code))
    failed = p.returncode != 0 and not out
    return out, (p.stderr.strip().splitlines()[-5:] if failed else [])


def pkg_cflags(pkgs):
    p = subprocess.run(["pkg-config", "--cflags", *pkgs], stdout=subprocess.PIPE, text=True)
    return p.stdout.split() if p.returncode == 0 else []


def clang_tidy(build, jobs):
    exe = shutil.which("clang-tidy")
    if not exe:
        return False, "clang-tidy: not installed", ["clang-tidy not found (make installs it)"]
    core, board = sources()
    core_flags = ["-std=c11", "-Ifirmware/include", "-Ifirmware/src", "-Ifirmware/src/seq",
                  "-Ifirmware/src/det", "-Ifirmware/device", "-I" + os.path.join(build, "gen")]
    board_flags = ["-std=c11", "-D_GNU_SOURCE", "-Ifirmware/include", "-Ifirmware/device",
                   "-Ifirmware/board/linux",
                   "-I" + os.path.join(build, "gen")] + pkg_cflags(["libmodbus", "zlib", "libcjson"])
    jobs_list = [(f, core_flags) for f in core] + [(f, board_flags) for f in board]
    supp = load_supp()
    seen, kept, dropped, errors = set(), [], 0, []
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs)) as ex:
        results = list(ex.map(lambda a: tidy_one(exe, *a), jobs_list))
    for (path, _), (found, err) in zip(jobs_list, results):
        if err:
            errors.append("%s: clang-tidy failed: %s" % (path, " / ".join(err)))
        for d in found:
            rel = os.path.relpath(d["file"], ROOT)
            key = (rel, d["line"], d["col"], d["checks"])
            if key in seen:  # a header's finding, once per including file
                continue
            seen.add(key)
            checks = d["checks"].split(",")
            hit = None
            for s in supp:
                if s["check"] in checks and s["file"].match(rel) and s["code"].search(d["code"]):
                    hit = s
                    break
            if hit:
                hit["used"] += 1
                dropped += 1
            else:
                kept.append("%s:%s: %s [%s]\n    %s" % (rel, d["line"], d["msg"], d["checks"],
                                                     d["code"].strip()))
    notes = ["note: suppression at tools/lint/clang-tidy.supp:%d matched nothing (%s, %s)"
             % (s["line"], s["check"], s["file"].pattern) for s in supp if not s["used"]]
    n = len(jobs_list)
    if not kept and not errors:
        return True, "clang-tidy: %d files, no finding (%d suppressed)" % (n, dropped), notes
    lines = errors + [line for k in sorted(kept) for line in k.splitlines()]
    return False, "clang-tidy: %d finding(s), %d error(s)" % (len(kept), len(errors)), lines + notes


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("-v", "--verbose", action="store_true", help="print notes on success too")
    args = ap.parse_args(argv)
    args.build = os.path.abspath(os.path.join(ROOT, args.build))
    os.chdir(ROOT)
    print("1..2")
    sys.stdout.flush()
    rc = 0
    for i, run in enumerate((cppcheck, clang_tidy), 1):
        ok, desc, lines = run(args.build, args.jobs)
        print("%s %d - %s" % ("ok" if ok else "not ok", i, desc))
        if lines and (not ok or args.verbose or any(line.startswith("note:") for line in lines)):
            print(diag(lines))
        sys.stdout.flush()
        rc |= 0 if ok else 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
