#!/usr/bin/env python3
"""Run the libFuzzer targets: a TAP smoke run for `make test`, or `make fuzz`.

    run_fuzz.py smoke --build build/fuzz [--seconds 20] [--jobs 2] [--seed 1]
    run_fuzz.py fuzz  --build build/fuzz [--seconds 600] [--jobs 2]
    run_fuzz.py strict --build build/fuzz-strict

smoke (TAP, two tests per target):
  1. every seed (tests/fuzz/corpus/<target>/) and every regression input
     (tests/fuzz/regressions/<target>/) run once: no crash, no failed
     property;
  2. a fixed number of fuzzing runs (SMOKE_RUNS, a few seconds each) from
     those inputs with a fixed --seed (--seed 0: libFuzzer picks one), so
     that a smoke run does about the same work each time rather than
     whatever a time limit allows on a loaded machine; new
     inputs go to a scratch corpus in BUILD/smoke/<target>/, never into the
     checked-in one; --seconds caps each. No crash. A crash prints
     libFuzzer's report, the crashing input's path and the command that
     reproduces it.
fuzz: each target for --seconds on its working corpus BUILD/corpus/<target>
  (created from the seeds and regression inputs, kept between runs), logs
  in BUILD/<target>.log with libFuzzer's final statistics, crashes in
  BUILD/artifacts/<target>/, a summary printed and written to
  BUILD/summary.txt. Exit status 1 when a target crashed.
strict: with fuzzers built without the known-finding exclusions
  (make fuzz-strict), every regression input run alone: each one that
  still fails is an open finding not fixed yet. Exit status 1 if any.
"""

import argparse
import concurrent.futures
import os
import re
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TARGETS = ("fuzz_det", "fuzz_frame", "fuzz_modbus", "fuzz_config")
MAX_LEN = {"fuzz_det": 8300, "fuzz_frame": 70000, "fuzz_modbus": 4096, "fuzz_config": 6000}
# smoke runs per target: about 3-5 s each on one core of the reference machine
SMOKE_RUNS = {"fuzz_det": 1500, "fuzz_frame": 1200, "fuzz_modbus": 50000, "fuzz_config": 100000}
COMMON = ["-timeout=10", "-rss_limit_mb=2048", "-print_final_stats=1"]
# what the code under test logs for every refused Modbus write (mb_server.c):
# counted, not kept (at 15,000 inputs a second it would fill the logs)
NOISE = re.compile(r"^plim-sensor: write refused ")


def run(cmd, log=None):
    """Run cmd; its output without the NOISE lines, as text (and into log,
    a file object, as it comes). Returns (exit status, text, lines dropped)."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         errors="replace")
    kept, dropped = [], 0
    for line in p.stdout:
        if NOISE.match(line):
            dropped += 1
            continue
        kept.append(line)
        if log:
            log.write(line)
    rc = p.wait()
    if log and dropped:
        log.write("# %d lines 'plim-sensor: write refused ...' left out\n" % dropped)
    return rc, "".join(kept), dropped


def inputs(target):
    """The checked-in inputs of a target: (seed files, regression files)."""
    out = []
    for sub in ("corpus", "regressions"):
        d = os.path.join(ROOT, "tests/fuzz", sub, target)
        files = sorted(os.path.join(d, f) for f in os.listdir(d)) if os.path.isdir(d) else []
        out.append([f for f in files if os.path.isfile(f) and not f.endswith(".md")])
    return out


def dict_args(target):
    d = os.path.join(ROOT, "tests/fuzz", target + ".dict")
    return ["-dict=" + d] if os.path.exists(d) else []


def stats(log):
    """libFuzzer's figures from a log: runs, exec/s, cov, ft, corpus."""
    s = {}
    for key in ("number_of_executed_units", "average_exec_per_sec", "new_units_added",
                "peak_rss_mb"):
        m = re.findall(r"^stat::%s:\s*(\d+)" % key, log, re.M)
        if m:
            s[key] = int(m[-1])
    m = re.findall(r"^#\d+\s+\w+\s+cov: (\d+) ft: (\d+) corp: (\d+)/(\S+)", log, re.M)
    if m:
        s["cov"], s["ft"], s["corp"], s["corp_size"] = int(m[-1][0]), int(m[-1][1]), int(m[-1][2]), m[-1][3]
    m = re.search(r"^INFO: Seed: (\d+)", log, re.M)
    if m:
        s["seed"] = int(m.group(1))
    return s


def artifact(log):
    m = re.findall(r"Test unit written to (\S+)", log)
    return m[-1] if m else None


def tail(text, n=40):
    return "\n".join(text.splitlines()[-n:])


def diag(text):
    return "\n".join("# " + line for line in text.splitlines())


# ------------------------------------------------------------------ smoke

def smoke_one(build, target, seconds, seed):
    """Two results (ok, description, details) for one target."""
    binary = os.path.join(build, "bin", target)
    seeds, regressions = inputs(target)
    results = []
    if not os.access(binary, os.X_OK):
        return [(False, "%s: replay" % target, "no binary %s (make fuzz-build)" % binary),
                (False, "%s: fuzzing" % target, "no binary")]
    # 1. replay
    files = seeds + regressions
    if not files:
        results.append((False, "%s: replay" % target, "no seed inputs in tests/fuzz/corpus/%s" % target))
    else:
        rc, out, _ = run([binary, *COMMON, *files])
        ran = len(re.findall(r"^Executed ", out, re.M))
        ok = rc == 0 and ran == len(files)
        why = "" if ok else "exit status %d, %d of %d inputs ran\n%s" % (
            rc, ran, len(files), tail(out))
        results.append((ok, "%s: %d seeds and %d regression inputs replayed" % (
            target, len(seeds), len(regressions)), why))
    # 2. fuzz for a while, from a scratch corpus
    work = os.path.join(build, "smoke", target)
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(os.path.join(work, "corpus"))
    dirs = [os.path.join(work, "corpus")]
    dirs += [os.path.join(ROOT, "tests/fuzz", sub, target) for sub in ("corpus", "regressions")
             if os.path.isdir(os.path.join(ROOT, "tests/fuzz", sub, target))]
    cmd = [binary, *COMMON, *dict_args(target), "-runs=%d" % SMOKE_RUNS[target],
           "-seed=%d" % seed, "-max_total_time=%d" % seconds,
           "-max_len=%d" % MAX_LEN[target], "-artifact_prefix=%s/" % work, *dirs]
    t0 = time.time()
    with open(os.path.join(work, "log"), "w") as f:
        rc, out, _ = run(cmd, f)
    s = stats(out)
    crash = artifact(out)
    ok = rc == 0 and crash is None and "number_of_executed_units" in s
    desc = "%s: %s runs of fuzzing in %.1f s, cov %s ft %s, seed %s" % (
        target, s.get("number_of_executed_units", "?"), time.time() - t0, s.get("cov", "?"),
        s.get("ft", "?"), s.get("seed", "?"))
    why = ""
    if not ok:
        why = tail(out)
        if crash:
            why += "\ncrashing input: %s\nreproduce: %s %s" % (crash, binary, crash)
            why += "\nthen keep it as tests/fuzz/regressions/%s/<name> (docs/reliability.md)" % target
    results.append((ok, desc, why))
    return results


def smoke(args):
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        futs = [ex.submit(smoke_one, args.build, t, args.seconds, args.seed) for t in TARGETS]
        results = [r for f in futs for r in f.result()]
    print("1..%d" % len(results))
    for i, (ok, desc, why) in enumerate(results, 1):
        print("%s %d - %s" % ("ok" if ok else "not ok", i, desc))
        if why:
            print(diag(why))
    sys.stdout.flush()
    return 0 if all(r[0] for r in results) else 1


# ------------------------------------------------------------------- fuzz

def fuzz_one(build, target, seconds):
    binary = os.path.join(build, "bin", target)
    corpus = os.path.join(build, "corpus", target)
    arts = os.path.join(build, "artifacts", target)
    os.makedirs(arts, exist_ok=True)
    if not os.path.isdir(corpus):
        os.makedirs(corpus)
        for f in sum(inputs(target), []):
            shutil.copy(f, corpus)
    log_path = os.path.join(build, target + ".log")
    cmd = [binary, *COMMON, *dict_args(target), "-max_total_time=%d" % seconds,
           "-max_len=%d" % MAX_LEN[target], "-artifact_prefix=%s/" % arts, corpus]
    t0 = time.time()
    with open(log_path, "w") as log:
        log.write("# %s\n" % " ".join(cmd))
        log.flush()
        rc, text, _ = run(cmd, log)
    s = stats(text)
    s.update(target=target, seconds=round(time.time() - t0), rc=rc,
             crash=artifact(text), log=log_path, corpus_files=len(os.listdir(corpus)))
    return s


def fuzz(args):
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as ex:
        rows = list(ex.map(lambda t: fuzz_one(args.build, t, args.seconds), TARGETS))
    lines = ["libFuzzer, %d s per target (%d at a time), %s" % (
        args.seconds, args.jobs, time.strftime("%Y-%m-%d %H:%M:%S")),
        "%-12s %8s %12s %9s %6s %7s %7s  %s" % ("target", "seconds", "executions", "exec/s",
                                               "cov", "ft", "corpus", "result")]
    for s in rows:
        result = "crash: %s" % s["crash"] if s["crash"] else (
            "ok" if s["rc"] == 0 else "exit status %d" % s["rc"])
        lines.append("%-12s %8d %12s %9s %6s %7s %7s  %s" % (
            s["target"], s["seconds"], s.get("number_of_executed_units", "?"),
            s.get("average_exec_per_sec", "?"), s.get("cov", "?"), s.get("ft", "?"),
            s.get("corp", "?"), result))
    summary = "\n".join(lines)
    print(summary)
    with open(os.path.join(args.build, "summary.txt"), "w") as f:
        f.write(summary + "\n")
    return 0 if all(s["rc"] == 0 and not s["crash"] for s in rows) else 1


# ----------------------------------------------------------------- strict

def strict(args):
    still = 0
    for target in TARGETS:
        binary = os.path.join(args.build, "bin", target)
        for f in inputs(target)[1]:
            rc, out, _ = run([binary, *COMMON, f])
            what = []
            for line in out.splitlines():
                if ("runtime error" in line or "FUZZ_CHECK" in line or "ERROR: Address" in line) \
                        and line not in what:
                    what.append(line)
            if rc != 0 or what:
                still += 1
                print("FAILS  %s" % os.path.relpath(f, ROOT))
                for w in what or ["exit status %d" % rc]:
                    print("         %s" % w)
            else:
                print("passes %s" % os.path.relpath(f, ROOT))
    print("%d regression input(s) still fail without the exclusions" % still)
    return 1 if still else 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("smoke", "fuzz", "strict"))
    ap.add_argument("--build", default=os.path.join(ROOT, "build/fuzz"))
    ap.add_argument("--seconds", type=int, default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1, help="smoke: libFuzzer's -seed (0: random)")
    args = ap.parse_args(argv)
    if args.seconds is None:
        args.seconds = 20 if args.mode == "smoke" else 600
    return {"smoke": smoke, "fuzz": fuzz, "strict": strict}[args.mode](args)


if __name__ == "__main__":
    sys.exit(main())
