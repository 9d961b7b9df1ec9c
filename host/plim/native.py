"""ctypes binding to the firmware core (build/lib/libplim.so).

What the host tools verify is the exact firmware code: this module loads the
shared library that ``make`` builds from ``firmware/src`` and wraps its C API
(``firmware/include/plim/*.h``). Set PLIM_LIB to load another build.

:func:`library_path` says which file is meant (an explicit path, else
$PLIM_LIB, else build/lib/libplim.so of this checkout) and :func:`load`
opens it; a missing or unloadable file is a LibraryError naming the file,
where its name came from and how to build it.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path
from typing import Optional, Tuple

from .errors import PlimError

_REPO = Path(__file__).resolve().parents[2]
DEFAULT_LIB = _REPO / "build" / "lib" / "libplim.so"

FORWARD, REVERSE = 0, 1


class NativeError(RuntimeError):
    """A C function returned an error code; .code holds it."""

    def __init__(self, lib: "Library", code: int, what: str):
        self.code = code
        super().__init__(f"{what}: {lib.strerror(code)} ({code})")


class LibraryError(PlimError):
    """libplim.so is missing or cannot be loaded (exit status 1)."""


def library_path(path: Optional[str] = None) -> Tuple[str, str]:
    """(the library file, where its name came from): ``path`` if given,
    else $PLIM_LIB, else build/lib/libplim.so of this checkout."""
    if path:
        return str(path), "given"
    env = os.environ.get("PLIM_LIB")
    if env:
        return env, "PLIM_LIB"
    return str(DEFAULT_LIB), "default"


def load(path: Optional[str] = None) -> ctypes.CDLL:
    """Open the firmware core library (see library_path); LibraryError if
    it is missing or is not a library this machine can load."""
    file, origin = library_path(path)
    via = {"PLIM_LIB": " (named by PLIM_LIB)", "given": ""}.get(origin, "")
    if (_REPO / "Makefile").is_file():
        build = f"build it with 'make' in {_REPO}"
    else:   # an installed package: the library is built in a source tree
        build = ("build it with 'make' in the plim source tree and set PLIM_LIB to its "
                 "build/lib/libplim.so")
    if not Path(file).is_file():
        raise LibraryError(f"the firmware core library {file}{via} is missing: {build}"
                           + (" or unset PLIM_LIB" if origin == "PLIM_LIB" else ""))
    try:
        return ctypes.CDLL(file)
    except OSError as e:
        raise LibraryError(f"cannot load the firmware core library {file}{via}: {e}; "
                           f"{build}") from None


class Library:
    def __init__(self, path: Optional[str] = None):
        self.path = library_path(path)[0]
        lib = self._lib = load(path)
        u32, p_u32 = ctypes.c_uint32, ctypes.POINTER(ctypes.c_uint32)
        lib.plim_strerror.restype = ctypes.c_char_p
        lib.plim_strerror.argtypes = [ctypes.c_int]
        lib.plim_seq_sizeof.restype = ctypes.c_size_t
        lib.plim_seq_sizeof.argtypes = []
        for name in ("plim_seq_family_size", "plim_seq_shipped_ids"):
            getattr(lib, name).restype = u32
            getattr(lib, name).argtypes = [ctypes.c_uint]
        sig = {
            "plim_seq_poly": [ctypes.c_uint, u32, p_u32],
            "plim_seq_is_primitive": [ctypes.c_uint, u32],
            "plim_seq_init": [ctypes.c_void_p, ctypes.c_uint, u32],
            "plim_seq_init_id": [ctypes.c_void_p, ctypes.c_uint, u32],
            "plim_seq_bit": [ctypes.c_void_p, u32],
            "plim_seq_state": [ctypes.c_void_p, u32, p_u32],
            "plim_seq_window": [ctypes.c_void_p, u32, u32, p_u32, ctypes.c_size_t],
            "plim_seq_locate": [ctypes.c_void_p, u32, ctypes.c_int, p_u32],
            "plim_seq_locate_dlog": [ctypes.c_void_p, u32, ctypes.c_int, p_u32],
        }
        for name, args in sig.items():
            fn = getattr(lib, name)
            fn.restype = ctypes.c_int
            fn.argtypes = args
        self.seq_size = int(lib.plim_seq_sizeof())

    @property
    def c(self):
        """The raw ctypes library."""
        return self._lib

    def strerror(self, code: int) -> str:
        return self._lib.plim_strerror(code).decode()

    def check(self, code: int, what: str) -> int:
        if code < 0:
            raise NativeError(self, code, what)
        return code

    def family_size(self, degree: int) -> int:
        return int(self._lib.plim_seq_family_size(degree))

    def shipped_ids(self, degree: int) -> int:
        return int(self._lib.plim_seq_shipped_ids(degree))

    def poly(self, degree: int, ident: int) -> int:
        out = ctypes.c_uint32()
        self.check(self._lib.plim_seq_poly(degree, ident, ctypes.byref(out)),
                   f"plim_seq_poly({degree}, {ident})")
        return out.value

    def sequence(self, degree: int, poly: Optional[int] = None,
                 ident: Optional[int] = None) -> "NativeSequence":
        return NativeSequence(self, degree, poly, ident)


class NativeSequence:
    """A plim_seq_t in a ctypes buffer, with the C functions as methods."""

    def __init__(self, lib: Library, degree: int, poly: Optional[int],
                 ident: Optional[int]):
        self.lib = lib
        self._buf = ctypes.create_string_buffer(lib.seq_size)
        c = lib.c
        if poly is None:
            lib.check(c.plim_seq_init_id(self._buf, degree, ident or 0),
                      f"plim_seq_init_id({degree}, {ident or 0})")
        else:
            lib.check(c.plim_seq_init(self._buf, degree, poly),
                      f"plim_seq_init({degree}, 0x{poly:X})")
        self.degree = degree
        self.period = (1 << degree) - 1

    def bit(self, k: int) -> int:
        return self.lib.check(self.lib.c.plim_seq_bit(self._buf, k), f"plim_seq_bit({k})")

    def state(self, k: int) -> int:
        out = ctypes.c_uint32()
        self.lib.check(self.lib.c.plim_seq_state(self._buf, k, ctypes.byref(out)),
                       f"plim_seq_state({k})")
        return out.value

    def window(self, k: int, n: int) -> list:
        words = (n + 31) // 32 or 1
        out = (ctypes.c_uint32 * words)()
        self.lib.check(self.lib.c.plim_seq_window(self._buf, k, n, out, words),
                       f"plim_seq_window({k}, {n})")
        return [(out[j // 32] >> (j % 32)) & 1 for j in range(n)]

    def locate(self, window: int, reverse: bool = False, dlog: bool = False) -> int:
        fn = self.lib.c.plim_seq_locate_dlog if dlog else self.lib.c.plim_seq_locate
        out = ctypes.c_uint32()
        self.lib.check(fn(self._buf, window, REVERSE if reverse else FORWARD,
                          ctypes.byref(out)), f"plim_seq_locate(0x{window:X})")
        return out.value


# ---------------------------------------------------------------- detector

class DetConfig(ctypes.Structure):
    """Mirror of plim_det_config_t (firmware/include/plim/detect.h)."""
    _fields_ = [
        ("seq", ctypes.c_void_p),
        ("pitch_um", ctypes.c_uint32),
        ("min_bits", ctypes.c_uint32),
        ("max_false_log2_q16", ctypes.c_int32),
        ("max_resid_q16", ctypes.c_uint32),
        ("min_margin", ctypes.c_uint32),
        ("fit_degree", ctypes.c_uint32),
        ("max_error_pct", ctypes.c_uint32),
        ("min_coverage_pct", ctypes.c_uint32),
    ]


class Reading(ctypes.Structure):
    """Mirror of plim_reading_t (firmware/device/measure.h)."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_us", ctypes.c_uint64),
        ("status", ctypes.c_int32),
        ("valid", ctypes.c_uint8),
        ("reverse", ctypes.c_uint8),
        ("tracking", ctypes.c_uint8),
        ("jump", ctypes.c_uint8),
        ("position_q16", ctypes.c_int64),
        ("position_nm", ctypes.c_int64),
        ("candidate", ctypes.c_uint8),
        ("sigma_nm", ctypes.c_uint32),
        ("ppb_q16", ctypes.c_uint32),
        ("lateral_q16", ctypes.c_int32),
        ("angle_mdeg", ctypes.c_int32),
        ("band_rows", ctypes.c_uint32),
        ("quality_q16", ctypes.c_uint32),
        ("bits", ctypes.c_uint32),
        ("erased", ctypes.c_uint32),
        ("errors", ctypes.c_uint32),
        ("false_log2_q16", ctypes.c_int32),
        ("edges", ctypes.c_uint32),
        ("resid_q16", ctypes.c_uint32),
        ("margin", ctypes.c_uint32),
        ("candidates", ctypes.c_uint32),
    ]


class TrackConfig(ctypes.Structure):
    """Mirror of plim_track_config_t (firmware/device/measure.h)."""
    _fields_ = [
        ("on", ctypes.c_uint8),
        ("max_accel_mm_s2", ctypes.c_uint32),
        ("max_speed_mm_s", ctypes.c_uint32),
        ("max_age_us", ctypes.c_uint32),
        ("cold_every", ctypes.c_uint32),
    ]


class DetResult(ctypes.Structure):
    """Mirror of plim_det_result_t."""
    _fields_ = [
        ("status", ctypes.c_int32),
        ("valid", ctypes.c_uint8),
        ("reverse", ctypes.c_uint8),
        ("position_q16", ctypes.c_int64),
        ("position_nm", ctypes.c_int64),
        ("bit_index", ctypes.c_int32),
        ("ppb_q16", ctypes.c_uint32),
        ("quality_q16", ctypes.c_uint32),
        ("bits", ctypes.c_uint32),
        ("erased", ctypes.c_uint32),
        ("errors", ctypes.c_uint32),
        ("edges", ctypes.c_uint32),
        ("resid_q16", ctypes.c_uint32),
        ("false_log2_q16", ctypes.c_int32),
        ("margin", ctypes.c_uint32),
        ("candidates", ctypes.c_uint32),
        ("sigma_q16", ctypes.c_uint32),
        ("tracked", ctypes.c_uint8),
    ]


class DetPrior(ctypes.Structure):
    """Mirror of plim_det_prior_t."""
    _fields_ = [
        ("lo_q16", ctypes.c_int64),
        ("hi_q16", ctypes.c_int64),
        ("ppb_q16", ctypes.c_uint32),
        ("reverse", ctypes.c_uint8),
    ]


class DetView(ctypes.Structure):
    """Mirror of plim_det_view_t (the view behind a result, plim_det_run_view)."""
    _fields_ = [
        ("edge_q16", ctypes.POINTER(ctypes.c_int32)),
        ("edge_flags", ctypes.POINTER(ctypes.c_uint8)),
        ("max_edges", ctypes.c_uint32),
        ("cell_q16", ctypes.POINTER(ctypes.c_int32)),
        ("cell_flags", ctypes.POINTER(ctypes.c_uint8)),
        ("max_cells", ctypes.c_uint32),
        ("edges", ctypes.c_uint32),
        ("cells", ctypes.c_uint32),
        ("gfirst", ctypes.c_int32),
        ("g_ref_q16", ctypes.c_int64),
        ("decoded", ctypes.c_uint8),
        ("reverse", ctypes.c_uint8),
        ("k_first", ctypes.c_uint32),
    ]


class FrameInfo(ctypes.Structure):
    """Mirror of plim_frame_info_t."""
    _fields_ = [
        ("tan_q16", ctypes.c_int32),
        ("lateral_q16", ctypes.c_int32),
        ("foot_q16", ctypes.c_int32),
        ("rows", ctypes.c_uint32),
        ("shift", ctypes.c_uint32),
    ]


#: plim_det_view_t flags (firmware/include/plim/detect.h)
EDGE_DROPPED, EDGE_RISING = 1, 2
CELL_BLACK, CELL_ERASED, CELL_ERROR, CELL_EXPECT = 1, 2, 4, 8


def _detector_fields(r) -> dict:
    """The fields a reading (plim_reading_t) and a core result
    (plim_det_result_t) share, in host units."""
    return {
        "ppb": r.ppb_q16 / 65536.0,
        "direction": "reverse" if r.reverse else "forward",
        "quality": r.quality_q16 / 65536.0,
        "bits": r.bits,
        "erased": r.erased,
        "errors": r.errors,
        "edges": r.edges,
        "resid_bits": r.resid_q16 / 65536.0,
        "false_log2": r.false_log2_q16 / 65536.0,
        "margin": r.margin,
        "candidates": r.candidates,
    }


class Detector:
    """The device layer's frame path (plim_measure_profile / _frame of
    firmware/device/measure.h, what plim-sensor and plim-detect run) on numpy
    profiles and frames, with its own context and workspace. track=True keeps
    the track from call to call (each call then gives its frame's end of
    exposure, t_us); else every call is a cold start."""

    def __init__(self, lib: Library, degree: int = 16, poly: Optional[int] = None,
                 ident: Optional[int] = None, pitch_um: int = 1000, track: bool = False,
                 **limits):
        self.lib = lib
        c = lib.c
        c.plim_det_sizeof_config.restype = ctypes.c_size_t
        c.plim_measure_sizeof_reading.restype = ctypes.c_size_t
        c.plim_measure_sizeof.restype = ctypes.c_size_t
        c.plim_det_sizeof_result.restype = ctypes.c_size_t
        if (c.plim_det_sizeof_config() != ctypes.sizeof(DetConfig)
                or c.plim_measure_sizeof_reading() != ctypes.sizeof(Reading)
                or c.plim_det_sizeof_result() != ctypes.sizeof(DetResult)):
            raise RuntimeError("libplim.so and plim.native disagree on struct layout")
        c.plim_det_config_default.argtypes = [ctypes.POINTER(DetConfig), ctypes.c_void_p]
        c.plim_det_config_default.restype = None
        c.plim_track_config_default.argtypes = [ctypes.POINTER(TrackConfig)]
        c.plim_track_config_default.restype = None
        c.plim_measure_work_bytes.argtypes = [ctypes.c_uint32] * 3
        c.plim_measure_work_bytes.restype = ctypes.c_size_t
        c.plim_measure_init.argtypes = [ctypes.c_void_p, ctypes.POINTER(DetConfig),
                                        ctypes.POINTER(TrackConfig), ctypes.c_void_p,
                                        ctypes.c_size_t]
        c.plim_measure_init.restype = ctypes.c_int
        c.plim_measure_set_work.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
        c.plim_measure_set_work.restype = None
        c.plim_measure_profile.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32,
                                           ctypes.c_uint64, ctypes.POINTER(Reading)]
        c.plim_measure_profile.restype = ctypes.c_int
        c.plim_measure_frame.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32,
                                         ctypes.c_uint32, ctypes.c_uint32, ctypes.c_size_t,
                                         ctypes.c_uint64, ctypes.POINTER(Reading)]
        c.plim_measure_frame.restype = ctypes.c_int
        c.plim_det_run_prior.argtypes = [ctypes.POINTER(DetConfig), ctypes.POINTER(DetPrior),
                                         ctypes.c_void_p, ctypes.c_uint32, ctypes.c_void_p,
                                         ctypes.c_size_t, ctypes.POINTER(DetResult)]
        c.plim_det_run_prior.restype = ctypes.c_int
        c.plim_det_status_name.argtypes = [ctypes.c_int]
        c.plim_det_status_name.restype = ctypes.c_char_p
        self.seq = lib.sequence(degree, poly=poly, ident=ident)
        self.cfg = DetConfig()
        c.plim_det_config_default(ctypes.byref(self.cfg), self.seq._buf)
        self.cfg.pitch_um = pitch_um
        track_keys = {f for f, _ in TrackConfig._fields_} - {"on"}
        self.track_cfg = TrackConfig()
        c.plim_track_config_default(ctypes.byref(self.track_cfg))
        self.track_cfg.on = 1 if track else 0
        for k, v in limits.items():
            if k in track_keys:
                setattr(self.track_cfg, k, v)
            elif hasattr(self.cfg, k):
                setattr(self.cfg, k, v)
            else:
                raise TypeError(f"unknown detector or tracking limit {k!r}")
        self._ctx = ctypes.create_string_buffer(int(c.plim_measure_sizeof()))
        self._work = ctypes.create_string_buffer(int(c.plim_measure_work_bytes(4096, 0, 0)) + 8)
        lib.check(c.plim_measure_init(self._ctx, ctypes.byref(self.cfg),
                                      ctypes.byref(self.track_cfg), self._work, len(self._work)),
                  "plim_measure_init")
        self.res = Reading()
        self._core_res = DetResult()
        self._t_us = 0

    def _t(self, t_us: Optional[int]) -> int:
        """The frame's end of exposure: given, or 10 ms after the last one."""
        self._t_us = int(t_us) if t_us is not None else self._t_us + 10000
        return self._t_us

    def run_frame(self, frame, t_us: Optional[int] = None) -> dict:
        """Read a camera frame (2-D uint8/uint16 array): the firmware's frame
        stage, then the detector; the reading moved to the foot of the
        perpendicular from the frame centre (docs/conventions.md section 3),
        as plim-detect --frame does. Adds lateral_px, angle_deg, band_rows."""
        import numpy as np
        a = np.ascontiguousarray(frame)
        if a.ndim != 2 or a.dtype not in (np.uint8, np.uint16):
            raise ValueError("a frame is a 2-D uint8 or uint16 array")
        h, w = a.shape
        c = self.lib.c
        work = ctypes.create_string_buffer(int(c.plim_measure_work_bytes(w, w, h)) + 8)
        c.plim_measure_set_work(self._ctx, work, len(work))
        try:
            rc = c.plim_measure_frame(self._ctx, a.ctypes.data, a.dtype.itemsize, w, h,
                                      a.strides[0], self._t(t_us), ctypes.byref(self.res))
        finally:
            c.plim_measure_set_work(self._ctx, self._work, len(self._work))
        out = self._reading(rc)
        r = self.res
        no_band = r.band_rows == 0
        out["lateral_px"] = None if no_band else r.lateral_q16 / 65536.0
        out["angle_deg"] = None if no_band else r.angle_mdeg / 1000.0
        out["band_rows"] = r.band_rows
        return out

    def run(self, profile, t_us: Optional[int] = None) -> dict:
        import numpy as np
        a = np.ascontiguousarray(profile, dtype=np.uint16)
        rc = self.lib.c.plim_measure_profile(self._ctx, a.ctypes.data, len(a), self._t(t_us),
                                             ctypes.byref(self.res))
        return self._reading(rc)

    def run_prior(self, profile, prior: dict) -> dict:
        """The core alone against a window, for the detector's benchmarks and
        golden files: plim_det_run_prior() with ``prior`` a mapping of lo_bits
        and hi_bits (the range of the reading, bits), reverse (bool) and
        optionally ppb (pixels per bit, 0 unknown). No track is kept; the
        reading is the core's (no frame geometry)."""
        import numpy as np
        a = np.ascontiguousarray(profile, dtype=np.uint16)
        c = self.lib.c
        pr = DetPrior(int(round(prior["lo_bits"] * 65536)), int(round(prior["hi_bits"] * 65536)),
                      int(round(prior.get("ppb", 0.0) * 65536)), 1 if prior["reverse"] else 0)
        r = self._core_res
        rc = c.plim_det_run_prior(ctypes.byref(self.cfg), ctypes.byref(pr), a.ctypes.data, len(a),
                                  self._work, len(self._work), ctypes.byref(r))
        has_pos = bool(r.bits and r.edges and r.ppb_q16)
        return {
            "valid": bool(r.valid),
            "status": c.plim_det_status_name(r.status).decode(),
            "rc": rc,
            "position_um": r.position_nm / 1000.0 if has_pos else None,
            "position_bits": r.position_q16 / 65536.0,
            "bit_index": r.bit_index if r.ppb_q16 else None,
            **_detector_fields(r),
            "sigma_bits": r.sigma_q16 / 65536.0,
            "tracked": bool(r.tracked),
        }

    def run_view(self, profile) -> dict:
        """The core alone, cold, with the view behind its result
        (plim_det_run_view(), what plim-sensor's snapshot serves): the
        result's fields, and edges (list of (position px Q16, flags)), cells
        (list of (left boundary px Q16, flags)), cells_end (px Q16), gfirst,
        g_ref_q16, decoded, reverse, k_first; flags as EDGE_* and CELL_*."""
        import numpy as np
        a = np.ascontiguousarray(profile, dtype=np.uint16)
        c = self.lib.c
        c.plim_det_run_view.argtypes = [ctypes.POINTER(DetConfig), ctypes.c_void_p,
                                        ctypes.c_void_p, ctypes.c_uint32, ctypes.c_void_p,
                                        ctypes.c_size_t, ctypes.POINTER(DetResult),
                                        ctypes.POINTER(DetView)]
        c.plim_det_run_view.restype = ctypes.c_int
        me, mc = len(a) // 4 + 16, len(a) // 2 + 8   # PLIM_DET_MAX_EDGES, _CELLS
        ep, ef = (ctypes.c_int32 * me)(), (ctypes.c_uint8 * me)()
        cp, cf = (ctypes.c_int32 * (mc + 1))(), (ctypes.c_uint8 * mc)()
        v = DetView(ctypes.cast(ep, ctypes.POINTER(ctypes.c_int32)),
                    ctypes.cast(ef, ctypes.POINTER(ctypes.c_uint8)), me,
                    ctypes.cast(cp, ctypes.POINTER(ctypes.c_int32)),
                    ctypes.cast(cf, ctypes.POINTER(ctypes.c_uint8)), mc)
        r = self._core_res
        rc = c.plim_det_run_view(ctypes.byref(self.cfg), None, a.ctypes.data, len(a),
                                 self._work, len(self._work), ctypes.byref(r), ctypes.byref(v))
        return {
            "rc": rc,
            "valid": bool(r.valid),
            "status": c.plim_det_status_name(r.status).decode(),
            "status_code": r.status,
            "position_q16": r.position_q16,
            **_detector_fields(r),
            "ppb_q16": r.ppb_q16,
            "false_log2_q16": r.false_log2_q16,
            "edges": [(ep[i], ef[i]) for i in range(v.edges)],
            "cells": [(cp[i], cf[i]) for i in range(v.cells)],
            "cells_end": cp[v.cells] if v.cells else None,
            "gfirst": v.gfirst,
            "g_ref_q16": v.g_ref_q16,
            "decoded": bool(v.decoded),
            "reverse": bool(v.reverse),
            "k_first": v.k_first,
        }

    def frame_profile(self, frame):
        """The frame stage alone (plim_frame_profile()): (profile as a list of
        ints, FrameInfo) for a 2-D uint8/uint16 frame."""
        import numpy as np
        a = np.ascontiguousarray(frame)
        h, w = a.shape
        c = self.lib.c
        c.plim_frame_work_bytes.argtypes = [ctypes.c_uint32]
        c.plim_frame_work_bytes.restype = ctypes.c_size_t
        c.plim_frame_profile.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_uint32,
                                         ctypes.c_uint32, ctypes.c_size_t, ctypes.c_void_p,
                                         ctypes.c_void_p, ctypes.c_size_t,
                                         ctypes.POINTER(FrameInfo)]
        c.plim_frame_profile.restype = ctypes.c_int
        nb = int(c.plim_frame_work_bytes(h))
        work = ctypes.create_string_buffer(nb + 8)
        prof = (ctypes.c_uint16 * w)()
        info = FrameInfo()
        self.lib.check(c.plim_frame_profile(a.ctypes.data, a.dtype.itemsize, w, h, a.strides[0],
                                            prof, work, nb, ctypes.byref(info)),
                       "plim_frame_profile")
        return list(prof), info

    def _reading(self, rc: int) -> dict:
        r = self.res
        valid = bool(r.valid)
        has_pos = valid or bool(r.candidate)
        return {
            "valid": valid,
            "status": self.lib.c.plim_det_status_name(r.status).decode(),
            "rc": rc,
            "position_um": r.position_nm / 1000.0 if has_pos else None,
            "position_bits": r.position_q16 / 65536.0,
            "bit_index": (r.position_q16 >> 16) if has_pos else None,
            **_detector_fields(r),
            "sigma_um": r.sigma_nm / 1000.0 if valid else None,
            "sigma_bits": r.sigma_nm / (1000.0 * self.cfg.pitch_um) if valid else 0.0,
            "tracking": bool(r.tracking),
            "jump": bool(r.jump),
            "t_us": r.t_us,
        }
