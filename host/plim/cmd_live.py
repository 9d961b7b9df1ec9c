"""``plim live``: the detector on a camera or a video file, drawn over the image.

Each frame goes through the same path as ``plim-detect --frame`` and ``plim
verify --images``: the firmware's frame stage finds the band and its angle,
sums it along the bars into a line profile, and the firmware detector reads
it, all through libplim.so. Over the image are drawn, as in the report's
figures 2 and 8:

* the band that was read (green when the reading is valid, red when not);
* above it, the bits of the sequence at the decoded position, one mark per
  bit at its place in the image (from the reading's position, pixels per bit
  and direction);
* the reference point, and a line of text: position in mm, bit index,
  pixels per bit, direction, quality and status.

Without a display (the usual case on a server or in CI) write the annotated
frames with ``--out`` (a video file by its suffix, or a directory of PNG
files) and the readings with ``--log`` (JSON lines); ``--show`` opens a
window where OpenCV has a GUI backend.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Optional, TextIO

import numpy as np

from . import frames as fr
from . import native
from . import sequence as sq
from .argtypes import add_pitch_options, int_arg as _int, whole_um
from .errors import PlimError, UsageError


class LiveError(UsageError):
    """A bad option value of ``plim live`` (exit status 2)."""


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "live", help="read a camera or a video file, with the reading drawn over the image",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", type=_int, metavar="INDEX",
                     help="a camera (OpenCV VideoCapture index, e.g. 0)")
    src.add_argument("--video", metavar="FILE", help="a video file, or an image sequence "
                     "pattern OpenCV understands (e.g. frames/frame_%%05d.png)")
    p.add_argument("--degree", type=_int, default=16, help="tape family (default 16)")
    p.add_argument("--id", type=_int, default=0, help="tape ID (default 0)")
    add_pitch_options(p, 1.0)
    p.add_argument("--out", metavar="FILE.avi|DIR",
                   help="write annotated frames: a video (by suffix: .avi, .mp4) or a "
                        "directory of PNG files")
    p.add_argument("--log", metavar="FILE.jsonl", help="write one JSON reading per frame")
    p.add_argument("--show", action="store_true", help="show a window (needs an OpenCV GUI)")
    p.add_argument("--max-frames", type=_int, default=0,
                   help="stop after this many frames (default 0: until the input ends)")
    p.set_defaults(func=cmd_live)
    return p


def annotate(image: np.ndarray, reading: dict, rows, seq: sq.Sequence) -> np.ndarray:
    """A BGR copy of the frame with the reading drawn over it."""
    import cv2

    img = image
    if img.dtype != np.uint8:
        img = (img.astype(np.float64) * (255.0 / max(1, int(img.max())))).astype(np.uint8)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()
    h, w = out.shape[:2]
    lo, hi = rows
    ok = reading.get("valid", False)
    colour = (0, 200, 0) if ok else (0, 0, 255)
    cv2.rectangle(out, (0, int(lo)), (w - 1, int(hi) - 1), colour, 1)
    cx = w // 2
    cv2.line(out, (cx, max(0, int(lo) - 6)), (cx, min(h - 1, int(hi) + 6)), (255, 128, 0), 1)
    if reading.get("ppb"):
        ppb = reading["ppb"]
        t_ref = reading["position_bits"]
        sign = -1.0 if reading["direction"] == "reverse" else 1.0
        y0, y1 = max(0, int(lo) - 8), max(1, int(lo) - 2)
        half_bits = (w / 2) / ppb
        for k in range(int(np.floor(t_ref - half_bits)) - 2, int(np.floor(t_ref + half_bits)) + 3):
            # image x of the two edges of tape bit k
            xa, xb = sorted((cx + sign * (k - t_ref) * ppb, cx + sign * (k + 1 - t_ref) * ppb))
            if xb < 0 or xa >= w or not seq.bit(k % seq.period):
                continue
            cv2.rectangle(out, (int(max(0, xa)), y0), (int(min(w - 1, xb)), y1), colour, -1)
    if reading.get("valid"):
        text = (f"{reading['position_um'] / 1000:.3f} mm  bit {reading['bit_index']}  "
                f"ppb {reading['ppb']:.2f}  {reading['direction']}  q {reading['quality']:.2f}")
    else:
        text = f"no reading: {reading.get('status')}"
    cv2.putText(out, text, (4, max(12, int(hi) + 14) if int(hi) + 14 < h else 12),
                cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
    return out


class _Writer:
    """Annotated frames to a video file or a directory of PNG files."""

    def __init__(self, target: Optional[str]):
        self.target = target
        self.video = None
        self.count = 0
        if target and Path(target).suffix.lower() not in (".avi", ".mp4", ".mkv"):
            try:
                Path(target).mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise PlimError(f"--out {target}: cannot create the directory: "
                                f"{e.strerror or e}") from None

    def write(self, img: np.ndarray) -> None:
        import cv2

        if not self.target:
            return
        suffix = Path(self.target).suffix.lower()
        if suffix in (".avi", ".mp4", ".mkv"):
            if self.video is None:
                fourcc = cv2.VideoWriter_fourcc(*("MJPG" if suffix == ".avi" else "mp4v"))
                self.video = cv2.VideoWriter(self.target, fourcc, 25.0,
                                             (img.shape[1], img.shape[0]))
                if not self.video.isOpened():
                    raise PlimError(f"--out {self.target}: cannot write this video (format "
                                    "or directory)")
            self.video.write(img)
        else:
            name = os.path.join(self.target, f"live_{self.count:05d}.png")
            try:
                ok = cv2.imwrite(name, img)
            except cv2.error as e:
                raise PlimError(f"cannot write {name}: {e}") from None
            if not ok:
                raise PlimError(f"cannot write {name}")
        self.count += 1

    def close(self) -> None:
        if self.video is not None:
            self.video.release()


def cmd_live(args, out: TextIO) -> int:
    import cv2

    try:
        seq = sq.Sequence(sq.check_degree(args.degree), ident=args.id,
                          poly=sq.poly_for_id(args.degree, args.id))
    except sq.SequenceError as e:
        raise LiveError(str(e)) from None
    if not (1 <= args.pitch_um <= 100000 and whole_um(args.pitch_um)):
        raise LiveError(f"the pitch must be a whole number of um, 1..100000 um "
                        f"(got {args.pitch_option})")
    if args.video is not None and "%" not in args.video and not Path(args.video).exists():
        raise LiveError(f"cannot open video {args.video}: no such file")
    for flag, path in (("--out", args.out), ("--log", args.log)):
        if path and not Path(path).resolve().parent.is_dir():
            raise LiveError(f"{flag} {path}: no directory {Path(path).resolve().parent}")
    det = native.Detector(native.Library(), degree=args.degree, ident=args.id,
                          pitch_um=int(round(args.pitch_um)))
    cap = cv2.VideoCapture(args.camera if args.camera is not None else args.video)
    if not cap.isOpened():
        what = f"camera {args.camera}" if args.camera is not None else f"video {args.video}"
        raise PlimError(f"cannot open {what}")
    log = None
    try:
        writer = _Writer(args.out)
        if args.log:
            try:
                log = open(args.log, "w")
            except OSError as e:
                raise PlimError(f"--log {args.log}: cannot write: {e.strerror or e}") from None
    except BaseException:
        cap.release()
        raise
    frames = valid = 0
    try:
        while not args.max_frames or frames < args.max_frames:
            ok, image = cap.read()
            if not ok:
                break
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
            rows = fr.band_rows(gray)       # for the drawing
            reading = det.run_frame(gray)   # the firmware's frame stage and detector
            reading["frame"] = frames
            reading["rows"] = [int(rows[0]), int(rows[1])]
            frames += 1
            valid += bool(reading["valid"])
            if log:
                try:
                    log.write(json.dumps(reading) + "\n")
                except OSError as e:
                    raise PlimError(f"--log {args.log}: cannot write: "
                                    f"{e.strerror or e}") from None
            shown = annotate(gray, reading, rows, seq)
            writer.write(shown)
            if args.show:
                cv2.imshow("plim live", shown)
                if cv2.waitKey(1) & 0xFF in (27, ord("q")):
                    break
    finally:
        cap.release()
        writer.close()
        if log:
            log.close()
    out.write(f"live: {frames} frames, {valid} valid\n")
    return 0
