"""The build follows what is installed and what changed, in one tree.

A copy of the tracked files in a temporary directory is built there (the
firmware objects and plim-sensor, with this Python for the generated tables
instead of a venv of its own); the main build/ is not touched. Checked:

- libcamera-dev arriving after a first build (pkg-config does not see it at
  first: PKG_CONFIG_LIBDIR without libcamera*.pc) gives a plim-sensor that
  links and has the camera source, and the core objects stay as they were;
- on a machine without it, the first make builds with what make's own run
  of tools/install-deps.sh brought (a stand-in that shows pkg-config the
  libcamera*.pc files when asked for libcamera-dev, then runs the real one);
- PLIM_LIBCAMERA=0 leaves the camera source out although it is installed,
  PLIM_LIBCAMERA=1 fails when pkg-config does not find it;
- CFLAGS rebuilds the C objects, CXXFLAGS the C++ one;
- touching a header rebuilds exactly the objects whose sources include it;
- a make after a make rebuilds nothing.

Whether plim-sensor has the camera source is what it says to
--source libcamera ("this build has no libcamera source" only without it).
"""

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SENSOR = "build/bin/plim-sensor"
NO_SOURCE = "this build has no libcamera source"
CAMERA_OBJ = "build/obj/firmware/board/linux/source_libcamera.o"
INCLUDE_DIRS = ("firmware/include", "firmware/src", "firmware/src/seq", "firmware/src/det",
                "firmware/device",
                "firmware/board/linux", "build/gen")


def source_files():
    """The tracked (and new, not ignored) files of the checkout."""
    r = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                       cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    if r.returncode == 0:
        return [p for p in r.stdout.decode().split("\0") if p]
    skip = {".git", "build", ".venv", "__pycache__", ".pytest_cache"}
    files = []
    for top, dirs, names in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in skip and not d.endswith(".egg-info")]
        files += [os.path.relpath(os.path.join(top, n), ROOT) for n in names]
    return files


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    top = tmp_path_factory.mktemp("build-tree")
    src = top / "src"
    for rel in source_files():
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    # the generated tables want host/plim with numpy: this Python has them;
    # venv stamps newer than host/pyproject.toml keep make from making one
    (src / "no-venv").mkdir()
    (src / "no-venv/.stamp-base").touch()
    (src / "no-venv/.stamp").touch()
    # pkg-config as on a machine without libcamera-dev, and its .pc files
    path = subprocess.run(["pkg-config", "--variable", "pc_path", "pkg-config"],
                          stdout=subprocess.PIPE, text=True, check=True).stdout.strip()
    dirs = path.split(":") + os.environ.get("PKG_CONFIG_PATH", "").split(":")
    pc, camera_pc = top / "pc-without-libcamera", top / "pc-libcamera"
    pc.mkdir()
    camera_pc.mkdir()
    for d in filter(None, dirs):
        for f in sorted(Path(d).glob("*.pc")):
            link = (camera_pc if f.name.startswith("libcamera") else pc) / f.name
            if not link.exists():
                link.symlink_to(f)
    real = src / "tools/install-deps.real.sh"
    (src / "tools/install-deps.sh").rename(real)
    (src / "tools/install-deps.sh").write_text(INSTALLER)
    (src / "tools/install-deps.sh").chmod(0o755)
    t = Tree(src, pc, camera_pc)
    assert t.pkg_config("libcamera", None), "pkg-config does not find libcamera (make installs libcamera-dev)"
    assert not t.pkg_config("libcamera", pc)
    assert t.pkg_config("libmodbus", pc)
    return t


INSTALLER = """#!/bin/sh
# the test's stand-in: libcamera-dev "installed" by showing pkg-config its .pc files
case " $* " in
*" libcamera-dev "*) [ -z "$TEST_INSTALLS_PC" ] || ln -sf "$TEST_INSTALLS_PC"/*.pc "$PKG_CONFIG_LIBDIR"/ ;;
esac
exec "$(dirname "$0")/install-deps.real.sh" "$@"
"""


class Tree:
    def __init__(self, path, pc_dir, camera_pc_dir):
        self.path, self.pc_dir, self.camera_pc_dir = path, pc_dir, camera_pc_dir

    @staticmethod
    def env(pc_dir, installs=None):
        """this environment without make's own variables; pkg-config reads
        only pc_dir if given; the stand-in installer adds installs to it"""
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("MAKE") and k not in ("MFLAGS", "PLIM_LIBCAMERA", "HAVE_LIBCAMERA",
                                                         "CFLAGS", "CXXFLAGS", "TEST_INSTALLS_PC")}
        if pc_dir:
            env.pop("PKG_CONFIG_PATH", None)
            env["PKG_CONFIG_LIBDIR"] = str(pc_dir)
        if installs:
            env["TEST_INSTALLS_PC"] = str(installs)
        return env

    def pkg_config(self, pkg, pc_dir):
        return subprocess.run(["pkg-config", "--exists", pkg], env=self.env(pc_dir)).returncode == 0

    def make(self, *args, hidden=False, pc_dir=None, installs=None, check=True):
        env = self.env(self.pc_dir if hidden else pc_dir, installs)
        r = subprocess.run(["make", "-j2", "--no-print-directory", "VENV=no-venv", f"PY={sys.executable}",
                            *args, SENSOR], cwd=self.path, env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
        if check:
            assert r.returncode == 0, f"make {' '.join(args)} {SENSOR}:\n{r.stdout[-4000:]}"
        return r

    def built(self):
        """mtime of every object and of plim-sensor"""
        files = list((self.path / "build/obj").rglob("*.o")) + [self.path / SENSOR]
        return {str(p.relative_to(self.path)): p.stat().st_mtime_ns for p in files if p.exists()}

    def sensor_says(self):
        """plim-sensor's answer to --source libcamera (a port that does not
        exist: with a camera it fails there, after the source opened): exit 1
        with the camera source (no camera, or no port), 2 without it (an
        option this build can never serve)"""
        r = subprocess.run([str(self.path / SENSOR), "--source", "libcamera",
                            "--port", str(self.path / "no-such-tty")],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=60)
        assert r.returncode == (2 if NO_SOURCE in r.stdout else 1), r.stdout
        return r.stdout

    def includes(self, rel, seen=None):
        """every header a source reaches through #include "..." """
        seen = set() if seen is None else seen
        path = self.path / rel
        for name in re.findall(r'^\s*#\s*include\s+"([^"]+)"', path.read_text(), re.M):
            for d in [path.parent] + [self.path / i for i in INCLUDE_DIRS]:
                hdr = d / name
                if hdr.is_file():
                    key = str(hdr.relative_to(self.path))
                    if key not in seen:
                        seen.add(key)
                        self.includes(key, seen)
                    break
        return seen

    def source_of(self, obj):
        stem = obj[len("build/obj/"):-len(".o")]
        for cand in (f"{stem}.c", f"{stem}.cpp", f"build/{stem}.c"):
            if (self.path / cand).is_file():
                return cand
        raise AssertionError(f"no source for {obj}")


def rebuilt(before, after):
    return {f for f in after if before.get(f) != after[f]}


def is_core(obj):
    return obj.startswith(("build/obj/firmware/src/", "build/obj/gen/"))


def test_libcamera_installed_after_a_build_links_with_the_camera_source(tree):
    tree.make(hidden=True)
    assert NO_SOURCE in tree.sensor_says()
    before = tree.built()
    tree.make()
    after = tree.built()
    assert NO_SOURCE not in tree.sensor_says()
    again = rebuilt(before, after)
    assert CAMERA_OBJ in again and "build/obj/firmware/board/linux/source.o" in again
    assert not {f for f in again if is_core(f)}, "the core does not depend on the camera"
    tree.make()
    assert rebuilt(after, tree.built()) == set()


def test_the_first_make_builds_with_what_its_installer_brought(tree):
    tree.make(hidden=True)
    assert NO_SOURCE in tree.sensor_says()
    bare = tree.path.parent / "pc-bare-machine"
    shutil.rmtree(bare, ignore_errors=True)
    shutil.copytree(tree.pc_dir, bare, symlinks=True)
    tree.make("deps", pc_dir=bare, installs=tree.camera_pc_dir)
    assert tree.pkg_config("libcamera", bare), "the installer did not run"
    assert NO_SOURCE not in tree.sensor_says()
    before = tree.built()
    tree.make(pc_dir=bare)
    assert rebuilt(before, tree.built()) == set()


def test_plim_libcamera_0_leaves_the_camera_source_out(tree):
    tree.make()
    assert NO_SOURCE not in tree.sensor_says()
    before = tree.built()
    tree.make("PLIM_LIBCAMERA=0")
    assert NO_SOURCE in tree.sensor_says()
    after = tree.built()
    again = rebuilt(before, after)
    assert "build/obj/firmware/board/linux/source.o" in again and SENSOR in again
    assert not {f for f in again if is_core(f)}
    tree.make("PLIM_LIBCAMERA=0")
    assert rebuilt(after, tree.built()) == set()
    tree.make()
    assert NO_SOURCE not in tree.sensor_says()


def test_plim_libcamera_1_fails_without_libcamera(tree):
    r = tree.make("PLIM_LIBCAMERA=1", hidden=True, check=False)
    assert r.returncode != 0 and "libcamera" in r.stdout, r.stdout[-4000:]
    r = tree.make("PLIM_LIBCAMERA=yes", check=False)
    assert r.returncode == 2 and "PLIM_LIBCAMERA=yes" in r.stdout, r.stdout[-4000:]


def test_cflags_and_cxxflags_rebuild_what_they_compile(tree):
    tree.make()
    t0 = tree.built()
    objects = {f for f in t0 if f.endswith(".o")}
    tree.make("CFLAGS=-DPLIM_BUILD_CHECK=1")
    t1 = tree.built()
    assert rebuilt(t0, t1) == (objects - {CAMERA_OBJ}) | {SENSOR}
    tree.make("CFLAGS=-DPLIM_BUILD_CHECK=1", "CXXFLAGS=-DPLIM_BUILD_CHECK=1")
    t2 = tree.built()
    assert rebuilt(t1, t2) == {CAMERA_OBJ, SENSOR}
    tree.make()
    assert rebuilt(t2, tree.built()) == objects | {SENSOR}


@pytest.mark.parametrize("header", ["firmware/device/config_store.h",
                                    "firmware/src/det/det_internal.h"])
def test_a_touched_header_rebuilds_its_includers_only(tree, header):
    tree.make()
    before = tree.built()
    objects = [f for f in before if f.endswith(".o")]
    expected = {f for f in objects if header in tree.includes(tree.source_of(f))}
    assert expected and len(expected) < len(objects), (header, expected)
    now = time.time_ns()
    os.utime(tree.path / header, ns=(now, now))
    tree.make()
    after = tree.built()
    assert rebuilt(before, after) - {SENSOR} == expected
    tree.make()
    assert rebuilt(after, tree.built()) == set()
