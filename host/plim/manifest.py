"""Tape manifests: the one reader of FILE.json beside a printed tape.

``plim tape`` writes the manifest (plim.tape.manifest); the sensor, ``plim-detect
--tape`` and the host tools are configured from it. Reading follows the
same rules here and in plim-detect (firmware/board/linux/plim_detect.c,
read_manifest), so that a manifest is either read as written or refused
with a message naming the file and the field:

* ``family``: an integer 7..24 (the degree M);
* ``id`` (an integer ID of the family) and/or ``polynomial`` (a string
  "0x..." naming a primitive polynomial of the family); when both are
  given they must name the same polynomial;
* ``pitch_mm`` (a number, mm) and/or ``pitch_um`` (a number, um): at least
  one; when both are given they must agree; the pitch is a whole number of
  um in 1..100000 (the detector's and the sensor's pitch are whole um);
* every other field must be one that plim tape writes (KNOWN_FIELDS): an
  unknown field (a misspelt ``pitch``, say) is an error, never ignored.

There are no defaults: a manifest without a pitch is refused rather than
read as 1 mm.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping, Optional

from . import sequence as sq
from .errors import UsageError

#: plim-detect reads at most this many bytes of a manifest
MAX_BYTES = 65536

#: the fields that say which tape it is (read by plim-detect too)
TAPE_FIELDS = ("family", "id", "polynomial", "pitch_mm", "pitch_um")

#: every field plim tape writes (plim.tape.manifest), this version and the
#: ones before ("format" and "dpi" were per manifest before "outputs")
KNOWN_FIELDS = frozenset(TAPE_FIELDS + (
    "polynomial_binary", "period", "start_bit", "bits", "end_bit", "start_mm", "end_mm",
    "kind", "height_mm", "quiet_mm", "label_every_mm", "tick_every_mm", "overlap_mm",
    "overlap_bits", "min_feature_mm", "outputs", "files", "format", "dpi", "page", "pages",
    "segment_count", "first_segment_own_bits", "segment_own_bits", "rows_per_page",
    "segments_rule", "segments", "joins", "geometry", "repair", "created_by",
    "created_utc",
))

PITCH_UM_MIN, PITCH_UM_MAX = 1, 100000


class ManifestError(UsageError):
    """A manifest that cannot be read as written: the message names the file
    and the field (exit status 2: it is named by an option)."""


@dataclass(frozen=True)
class TapeRef:
    """Which tape: family (degree), ID, polynomial word and pitch in um."""
    degree: int
    ident: int
    poly: int
    pitch_um: int

    @property
    def pitch_mm(self) -> float:
        return self.pitch_um / 1000.0


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(float(v)))


def pitch_um_of(obj: Mapping[str, Any], where: str, default: Optional[float] = None) -> int:
    """The pitch in whole um from ``pitch_mm`` and/or ``pitch_um`` of obj
    (both: they must agree); ``default`` (um) when neither is there, or a
    ManifestError naming ``where`` and the field."""
    mm, um = obj.get("pitch_mm"), obj.get("pitch_um")
    for name, v in (("pitch_mm", mm), ("pitch_um", um)):
        if name in obj and not _is_num(v):
            raise ManifestError(f"{where}: \"{name}\" must be a number (got {json.dumps(v)})")
    if mm is None and um is None:
        if default is None:
            raise ManifestError(f"{where}: no pitch: needs \"pitch_mm\" (mm) or "
                                "\"pitch_um\" (um)")
        value, name = float(default), "pitch_um"
    elif um is None:
        value, name = float(mm) * 1000.0, "pitch_mm"
    else:
        value, name = float(um), "pitch_um"
        if mm is not None and abs(float(mm) * 1000.0 - value) > 1e-6 * max(1.0, value):
            raise ManifestError(f"{where}: \"pitch_mm\" {mm:g} and \"pitch_um\" {um:g} "
                                "disagree")
    if not PITCH_UM_MIN <= value <= PITCH_UM_MAX:
        raise ManifestError(f"{where}: \"{name}\" must be {PITCH_UM_MIN}..{PITCH_UM_MAX} um "
                            f"(got {value:g} um)")
    if abs(value - round(value)) > 1e-6 * max(1.0, value):
        raise ManifestError(f"{where}: \"{name}\" must be a whole number of um "
                            f"(got {value:g} um)")
    return int(round(value))


def tape_of(obj: Any, where: str) -> TapeRef:
    """The tape a manifest (a parsed JSON object) describes, by the rules
    above; ManifestError naming ``where`` and the field otherwise."""
    if not isinstance(obj, dict):
        raise ManifestError(f"{where}: not a JSON object")
    unknown = sorted(k for k in obj if k not in KNOWN_FIELDS)
    if unknown:
        raise ManifestError(f"{where}: unknown field \"{unknown[0]}\" (not one plim tape "
                            "writes)")
    fam = obj.get("family")
    if not _is_int(fam) or not sq.MIN_DEGREE <= fam <= sq.MAX_DEGREE:
        what = "missing" if "family" not in obj else f"got {json.dumps(fam)}"
        raise ManifestError(f"{where}: \"family\" must be an integer degree "
                            f"{sq.MIN_DEGREE}..{sq.MAX_DEGREE} ({what})")
    ident, poly = obj.get("id"), obj.get("polynomial")
    if "id" in obj and (not _is_int(ident) or not 0 <= ident < sq.family_size(fam)):
        raise ManifestError(f"{where}: \"id\" must be an ID 0..{sq.family_size(fam) - 1} of "
                            f"family {fam} (got {json.dumps(ident)})")
    if "polynomial" in obj:
        word = None
        if isinstance(poly, str):
            try:
                word = int(poly, 16) if poly.lower().startswith("0x") else None
            except ValueError:
                word = None
        if word is None or not sq.is_primitive(word, fam):
            raise ManifestError(f"{where}: \"polynomial\" must be a primitive polynomial of "
                                f"family {fam} as a string like \"0x1002D\" "
                                f"(got {json.dumps(poly)})")
        poly = word
    if ident is None and poly is None:
        raise ManifestError(f"{where}: needs \"id\" or \"polynomial\"")
    if ident is not None and poly is not None and sq.poly_for_id(fam, ident) != poly:
        raise ManifestError(f"{where}: \"id\" {ident} and \"polynomial\" 0x{poly:X} disagree "
                            f"(ID {ident} of family {fam} is "
                            f"0x{sq.poly_for_id(fam, ident):X})")
    if ident is None:
        ident = sq.id_of_poly(poly, fam)
    if poly is None:
        poly = sq.poly_for_id(fam, ident)
    return TapeRef(fam, int(ident), int(poly), pitch_um_of(obj, where))


class _Duplicate(Exception):
    pass


def _no_duplicates(pairs):
    """A JSON object whose keys are all different (readers disagree on which
    of two equal keys counts)."""
    seen = {}
    for k, v in pairs:
        if k in seen:
            raise _Duplicate(k)
        seen[k] = v
    return seen


def parse(data: bytes, where: str) -> dict:
    """The JSON object of a manifest's bytes DATA (ManifestError naming
    WHERE when it is too large for plim-detect, is not JSON, repeats a
    field or is not an object)."""
    if len(data) > MAX_BYTES:
        raise ManifestError(f"{where}: larger than {MAX_BYTES // 1024} KiB, not a tape manifest")
    try:
        obj = json.loads(data.decode("utf-8"), object_pairs_hook=_no_duplicates)
    except _Duplicate as e:
        raise ManifestError(f"{where}: field \"{e}\" given twice") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ManifestError(f"{where}: not valid JSON ({e})") from None
    if not isinstance(obj, dict):
        raise ManifestError(f"{where}: not a JSON object")
    return obj


def load(path: str) -> dict:
    """The JSON object of a manifest file (ManifestError naming the file when
    it cannot be read, is too large for plim-detect, or is not JSON)."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_BYTES + 1)
    except OSError as e:
        raise ManifestError(f"{path}: {e.strerror or e}") from None
    return parse(data, path)


def read(path: str) -> tuple:
    """(the manifest's JSON object, the TapeRef it describes)."""
    obj = load(path)
    return obj, tape_of(obj, os.fspath(path))
