"""`plim tape` (host/plim/tape.py, host/plim/cmd_tape.py): outputs read back.

The PDF is rasterised with poppler (pdftoppm) and its words located with
pdftotext -bbox, the SVG is parsed (its rect elements are the geometry), the
PNG is read with OpenCV; bars are decoded along the bar band and compared
with plim.sequence and with the pitch (edges at k * pitch from the tape
start, within half a pixel of the raster).
"""

from __future__ import annotations

import argparse
import glob
import io
import json
import math
import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest

from plim import cmd_tape
from plim import tape as tp
from plim.sequence import Sequence, SequenceError

ROOT = Path(__file__).resolve().parents[2]
DETECT = ROOT / "build" / "bin" / "plim-detect"
SEQS = {}


def seq(degree=16, ident=0):
    if (degree, ident) not in SEQS:
        SEQS[degree, ident] = Sequence(degree, ident=ident)
    return SEQS[degree, ident]


def run(argv, cwd):
    """Parse and run `tape ARGV` as plim.cli.main will: (code, stdout, stderr)."""
    ap = argparse.ArgumentParser(prog="plim")
    sub = ap.add_subparsers(dest="command")
    cmd_tape.register(sub)
    args = ap.parse_args(["tape", *argv])
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        code = args.func(args, out)
    except (tp.TapeError, SequenceError) as e:
        err.write(f"plim tape: error: {e}\n")
        code = 2
    finally:
        os.chdir(old)
    return code, out.getvalue(), err.getvalue()


def ok(argv, cwd):
    code, out, err = run(argv, cwd)
    assert code == 0, err
    return out


def manifest_of(path):
    with open(os.path.splitext(str(path))[0] + ".json") as f:
        return json.load(f)


# --------------------------------------------------------------- rasters


def need_poppler():
    if shutil.which("pdftoppm") is None:
        pytest.skip("poppler's pdftoppm is not installed (apt-get install poppler-utils)")


def pdf_pages(path, dpi, first=None, last=None):
    """Grey rasters of the PDF's pages (pdftoppm -gray)."""
    need_poppler()
    prefix = str(path) + ".r"
    cmd = ["pdftoppm", "-r", str(dpi), "-gray"]
    if first:
        cmd += ["-f", str(first), "-l", str(last or first)]
    subprocess.run(cmd + [str(path), prefix], check=True, capture_output=True)
    files = sorted(glob.glob(prefix + "-*.pgm"),
                   key=lambda f: int(re.search(r"-(\d+)\.pgm$", f).group(1)))
    imgs = [cv2.imread(f, cv2.IMREAD_UNCHANGED) for f in files]
    for f in files:
        os.unlink(f)
    return imgs


def pdf_page_sizes(path):
    """[(width_pt, height_pt)] per page, from pdfinfo."""
    need_poppler()
    info = subprocess.run(["pdfinfo", str(path)], check=True, capture_output=True,
                          text=True).stdout
    n = int(re.search(r"^Pages:\s+(\d+)", info, re.M).group(1))
    info = subprocess.run(["pdfinfo", "-f", "1", "-l", str(n), str(path)], check=True,
                          capture_output=True, text=True).stdout
    sizes = [(float(w), float(h)) for w, h in
             re.findall(r"^Page\s+\d+ size:\s+([\d.]+) x ([\d.]+) pts", info, re.M)]
    assert len(sizes) == n
    return sizes


def pdf_words(path, page):
    """[(text, x0, y0, x1, y1) in mm] of one page, from pdftotext -bbox."""
    need_poppler()
    html = subprocess.run(["pdftotext", "-bbox", "-f", str(page), "-l", str(page),
                           str(path), "-"], check=True, capture_output=True, text=True).stdout
    k = 25.4 / 72
    return [(w, float(a) * k, float(b) * k, float(c) * k, float(d) * k) for a, b, c, d, w in
            re.findall(r'<word xMin="([\d.]+)" yMin="([\d.]+)" xMax="([\d.]+)" '
                       r'yMax="([\d.]+)">([^<]*)</word>', html)]


def profile(img, seg, page_frame_height, rotated, s, y=None):
    """Grey values along the tape (tape frame x, pixel units) through the band."""
    y = (seg["band_y_mm"][0] + seg["band_y_mm"][1]) / 2 if y is None else y
    if rotated:
        return img[:, int((page_frame_height - y) * s)].astype(float)
    return img[int(y * s), :].astype(float)


def decode(prof, x0_px, ppb, n):
    """Bits sampled at bit centres: black (< 128) = 1."""
    idx = np.floor(x0_px + (np.arange(n) + 0.5) * ppb).astype(int)
    return (prof[idx] < 128).astype(np.uint8)


def edge_errors(prof, x0_px, ppb, bits, ref_px=None):
    """For every black/white transition k (including the tape's two ends when
    the bit there is black), the measured edge minus ref + k * ppb, pixels.
    The edge is measured by coverage: in a window [a, a+2w) around it, the
    white (or black) left of the edge adds up to (edge - a) pixels."""
    ref = x0_px if ref_px is None else ref_px
    padded = np.concatenate(([0], bits, [0]))
    w = int(max(1, min(4, ppb / 2 - 1)))
    errs, ks = [], []
    for k in range(len(padded) - 1):
        if padded[k] == padded[k + 1]:
            continue
        e = x0_px + k * ppb
        a = int(math.floor(e)) - w + 1
        win = prof[a:a + 2 * w]
        left_white = padded[k] == 0
        frac = (win / 255.0) if left_white else (1 - win / 255.0)
        # left part of the window is the left bit's colour; count it
        measured = a + float(np.clip(frac, 0, 1).sum())
        errs.append(measured - (ref + k * ppb))
        ks.append(k)
    return np.array(ks), np.array(errs)


def check_segment_raster(img, m, seg, s, ref="ideal"):
    """Decode one segment of a raster against the sequence; edges within half
    a pixel of k * pitch from the tape start; the pitch fitted from all
    edges; the quiet zones and the band rows all agree."""
    pg = m["page"]
    fh = pg["tape_frame_mm"][1]
    p = m["pitch_mm"]
    ppb = p * s
    n = seg["bits"]
    want = seq(m["family"], m["id"]).window(seg["start_bit"], n)
    x0 = seg["x_mm"] * s
    x0_px = round(x0) if ref == "rounded" else x0
    y0, y1 = seg["band_y_mm"]
    for y in (y0 + 0.15, (y0 + y1) / 2, y1 - 0.15):   # the whole band, not one row
        prof = profile(img, seg, fh, pg["rotated"], s, y)
        got = decode(prof, x0_px, ppb, n)
        assert np.array_equal(got, want), f"bits differ at y={y:.2f} mm"
    prof = profile(img, seg, fh, pg["rotated"], s)
    ks, errs = edge_errors(prof, x0_px, ppb, want)
    assert len(ks) > 10
    assert np.abs(errs).max() <= 0.5, f"edge off by {np.abs(errs).max():.2f} px"
    # the pitch: slope of the measured edges against k
    slope = np.polyfit(ks, ks * ppb + errs, 1)[0]
    assert abs(slope / s - p) < 2e-4 * p + 1.0 / (s * n)   # one pixel over the span
    # quiet zones: white along the band before the first and after the last bit
    if seg["index"] == 1 and m["quiet_mm"] > 0:
        q = prof[int(math.ceil(x0 - m["quiet_mm"] * s)) + 1:int(math.floor(x0_px)) - 1]
        assert len(q) > 0 and q.min() > 250
    if seg["index"] == m["segment_count"] and m["quiet_mm"] > 0:
        xe = x0_px + n * ppb
        q = prof[int(math.ceil(xe)) + 1:int(math.floor(xe + m["quiet_mm"] * s)) - 1]
        assert len(q) > 0 and q.min() > 250


def scale_bar_px(img, m, page_height_mm, s):
    """Length of the 100 mm scale bar in a raster (non-rotated page)."""
    margin = m["page"]["margin_mm"]
    y = page_height_mm - margin - tp.FOOTER_H + 2.5
    row = img[int(y * s), :]
    black = np.flatnonzero(row < 128)
    assert len(black)
    # coverage-based length of the run starting near the margin
    a, b = int(margin * s) - 3, int((margin + 100) * s) + 4
    return float((1 - row[a:b] / 255.0).sum())


# --------------------------------------------------------------- PDF


@pytest.mark.parametrize("degree,ident,pitch,start,bits", [
    (16, 0, 1.0, 1000, 200),
    (10, 5, 0.5, 37, 300),
])
def test_pdf_read_back_bits_pitch_page_size(tmp_path, degree, ident, pitch, start, bits):
    out = tmp_path / "t.pdf"
    ok(["--degree", str(degree), "--id", str(ident), "--pitch-mm", str(pitch),
        "--start", str(start), "--bits", str(bits), "-o", "t.pdf"], tmp_path)
    assert sorted(os.listdir(tmp_path)) == ["t.json", "t.pdf"]
    m = manifest_of(out)
    assert (m["family"], m["id"], m["pitch_mm"], m["start_bit"], m["bits"]) == (
        degree, ident, pitch, start, bits)
    assert m["polynomial"] == f"0x{seq(degree, ident).poly:X}"
    (w_pt, h_pt), = pdf_page_sizes(out)
    assert abs(w_pt * 25.4 / 72 - m["page"]["width_mm"]) < 0.01
    assert abs(h_pt * 25.4 / 72 - m["page"]["height_mm"]) < 0.01
    assert abs(m["page"]["width_mm"] - (2 * 5 + 2 * 5 + bits * pitch)) < 1e-6 or bits * pitch < 100
    dpi = 600
    s = dpi / 25.4
    img, = pdf_pages(out, dpi)
    assert img.shape == (round(h_pt / 72 * dpi), round(w_pt / 72 * dpi))
    seg, = m["segments"]
    check_segment_raster(img, m, seg, s)
    assert abs(scale_bar_px(img, m, m["page"]["height_mm"], s) - 100 * s) <= 1.0


def test_pdf_sheet_and_roll_page_sizes(tmp_path):
    mm = 72 / 25.4
    cases = [("A4", (297, 210)), ("Letter", (279.4, 215.9)), ("roll:40x400", (40, 400))]
    for i, (page, (w, h)) in enumerate(cases):
        ok(["--length-mm", "450", "--page", page, "-o", f"p{i}.pdf"], tmp_path)
        sizes = pdf_page_sizes(tmp_path / f"p{i}.pdf")
        m = manifest_of(tmp_path / f"p{i}.pdf")
        assert len(sizes) == m["pages"] >= 1
        for wp, hp in sizes:
            assert abs(wp - w * mm) < 0.01 and abs(hp - h * mm) < 0.01, (page, wp, hp)
        assert (m["page"]["width_mm"], m["page"]["height_mm"]) == (w, h)


def test_pdf_500_mm_on_a4_splits_into_labelled_contiguous_pages(tmp_path):
    """One strip per page (80 mm tape on A4): 2 pages; segments adjacent in
    their own ranges, each printing overlap_bits past its end; every page
    decodes to the sequence and is labelled with its bit range."""
    out = tmp_path / "long.pdf"
    ok(["--length-mm", "500", "--height-mm", "80", "--page", "A4", "--start", "3000",
        "-o", "long.pdf"], tmp_path)
    m = manifest_of(out)
    segs = m["segments"]
    assert m["pages"] == 2 and len(pdf_page_sizes(out)) == 2
    assert [sg["page"] for sg in segs] == [1, 2]
    assert segs[0]["start_bit"] == 3000 and segs[-1]["end_bit"] == 3500
    ov = math.ceil(5.0 / 1.0)
    for a, b in zip(segs, segs[1:]):
        assert b["start_bit"] == a["own_end_bit"]          # adjacent own ranges
        assert a["end_bit"] == a["own_end_bit"] + ov       # printed overlap
        assert a["overlap_bits"] == ov
    assert segs[-1]["end_bit"] == segs[-1]["own_end_bit"]
    dpi = 300
    s = dpi / 25.4
    imgs = pdf_pages(out, dpi)
    assert len(imgs) == 2
    for sg in segs:
        check_segment_raster(imgs[sg["page"] - 1], m, sg, s)
        words = [w[0] for w in pdf_words(out, sg["page"])]
        label = f"{sg['start_bit']}-{sg['end_bit'] - 1}"
        assert label in words, words[:30]
        assert f"{sg['index']}/2" in words


def test_stacked_rows_on_a4_are_contiguous_and_fit(tmp_path):
    """2.5 m at the default height: several strips per A4 page, two pages."""
    out = tmp_path / "rows.pdf"
    ok(["--length-mm", "2500", "--page", "A4", "-o", "rows.pdf"], tmp_path)
    m = manifest_of(out)
    segs = m["segments"]
    assert m["pages"] == 2 and len(pdf_page_sizes(out)) == 2
    assert m["rows_per_page"] > 1
    prev = None
    for sg in segs:
        if prev is not None:
            assert sg["start_bit"] == prev["own_end_bit"]
            assert sg["page"] == prev["page"] and sg["row"] == prev["row"] + 1 or \
                sg["page"] == prev["page"] + 1 and sg["row"] == 1
            if sg["page"] == prev["page"]:
                assert sg["strip_y_mm"][0] >= prev["strip_y_mm"][1]
        assert sg["strip_y_mm"][1] <= 210 - 10 - tp.FOOTER_H
        assert sg["x_mm"] + sg["bits"] * 1.0 <= 297 - 10 + 1e-9
        prev = sg
    img = pdf_pages(out, 200, 2)[0]
    page2 = [sg for sg in segs if sg["page"] == 2]
    for sg in page2:
        check_segment_raster(img, m, sg, 200 / 25.4)


def test_pdf_labels_and_info_line_never_over_the_band(tmp_path):
    out = tmp_path / "lab.pdf"
    ok(["--start", "12345", "--bits", "120", "--label-every-mm", "10", "-o", "lab.pdf"],
       tmp_path)
    m = manifest_of(out)
    seg, = m["segments"]
    y0, y1 = seg["band_y_mm"]
    words = pdf_words(out, 1)
    labels = [w for w in words if re.fullmatch(r"\d+", w[0])
              and y1 < w[2] < seg["strip_y_mm"][1]]
    # every 10 mm from 12350 to 12460 mm, centred on its coordinate
    assert [int(w[0]) for w in labels] == list(range(12350, 12465 + 1, 10))
    for text, xa, ya, xb, yb in labels:
        x = seg["x_mm"] + int(text) - 12345
        assert abs((xa + xb) / 2 - x) < 0.3
    for text, xa, ya, xb, yb in words:
        assert yb <= y0 or ya >= y1, f"{text!r} over the bar band"
    info = " ".join(w[0] for w in words if w[4] < y0)
    assert "family 16 ID 0 poly 0x1002D" in info and "pitch 1 mm" in info
    assert "bits 12345-12464" in info


# --------------------------------------------------------------- SVG


def svg_rects(path):
    """viewBox, size in mm and [(x, y, w, h, class)] of every rect, mapped
    through the group transforms to the tape frame (pages here are not
    rotated)."""
    root = ET.parse(path).getroot()
    ns = "{http://www.w3.org/2000/svg}"
    vb = [float(v) for v in root.get("viewBox").split()]
    size = (root.get("width"), root.get("height"))
    rects = [(float(r.get("x")), float(r.get("y")), float(r.get("width")),
              float(r.get("height")), r.get("class")) for r in root.iter(ns + "rect")]
    texts = [(t.text, float(t.get("x")), float(t.get("y")), float(t.get("font-size")),
              t.get("text-anchor"), t.get("class")) for t in root.iter(ns + "text")]
    return vb, size, rects, texts


def test_svg_read_back_bits_edges_and_size(tmp_path):
    out = tmp_path / "t.svg"
    p, start, n = 0.8, 40000, 250
    ok(["--pitch-mm", str(p), "--start", str(start), "--bits", str(n), "-o", "t.svg"],
       tmp_path)
    m = manifest_of(out)
    vb, size, rects, texts = svg_rects(out)
    W, H = m["page"]["width_mm"], m["page"]["height_mm"]
    assert size == (f"{W}mm", f"{H}mm") and vb == [0, 0, W, H]
    seg, = m["segments"]
    x0, (y0, y1) = seg["x_mm"], seg["band_y_mm"]
    bars = [r for r in rects if r[4] == "bar"]
    want = seq().window(start, n)
    got = np.zeros(n, np.uint8)
    for x, y, w, h, _ in bars:
        assert abs(y - y0) < 1e-9 and abs(h - (y1 - y0)) < 1e-9
        ka, kb = (x - x0) / p, (x + w - x0) / p
        assert abs(ka - round(ka)) < 1e-6 and abs(kb - round(kb)) < 1e-6   # edges at k * p
        got[round(ka):round(kb)] = 1
    assert np.array_equal(got, want)
    # nothing but bars touches the band (quiet zones included), text included
    qa, qb = x0 - m["quiet_mm"], x0 + n * p + m["quiet_mm"]
    for x, y, w, h, kind in rects:
        if kind not in ("bar", "paper"):
            assert y + h <= y0 - 1 or y >= y1 + 1, kind
        if kind == "bar":
            assert x >= x0 - 1e-9 and x + w <= x0 + n * p + 1e-9
    for text, x, y, size_, anchor, kind in texts:
        top, bottom = y - tp.ASCENT * size_, y + tp.DESCENT * size_
        assert bottom <= y0 or top >= y1, text
    assert any(k == "info" and f"bits {start}-{start + n - 1}" in t
               for t, *_, k in texts)
    assert qb - qa == pytest.approx(n * p + 10)


def test_svg_multi_page_files(tmp_path):
    out = ok(["--length-mm", "600", "--height-mm", "90", "--page", "Letter", "-o", "m.svg"],
             tmp_path)
    m = manifest_of(tmp_path / "m.svg")
    assert m["pages"] == 3
    assert m["files"] == ["m-1.svg", "m-2.svg", "m-3.svg"]
    assert sorted(os.listdir(tmp_path)) == ["m-1.svg", "m-2.svg", "m-3.svg", "m.json"]
    assert "wrote m-2.svg" in out
    bits = np.zeros(600, np.uint8)
    for sg, f in zip(m["segments"], m["files"]):
        vb, size, rects, _ = svg_rects(tmp_path / f)
        assert size == ("279.4mm", "215.9mm")
        for x, y, w, h, kind in rects:
            if kind == "bar":
                ka = round((x - sg["x_mm"]) + sg["start_bit"])
                bits[ka:ka + round(w)] = 1
    assert np.array_equal(bits, seq().window(0, 600))


# --------------------------------------------------------------- PNG


def png_dpi(path):
    data = Path(path).read_bytes()
    i = data.index(b"pHYs")
    ppm_x = int.from_bytes(data[i + 4:i + 8], "big")
    assert data[i + 12] == 1
    return ppm_x * 0.0254


@pytest.mark.parametrize("dpi,pitch", [(400, 0.8), (300, 1.0)])
def test_png_read_back_exact_pixel_grid(tmp_path, dpi, pitch):
    ok(["--pitch-mm", str(pitch), "--start", "777", "--bits", "200", "--dpi", str(dpi),
        "-o", "t.png"], tmp_path)
    m = manifest_of(tmp_path / "t.png")
    img = cv2.imread(str(tmp_path / "t.png"), cv2.IMREAD_UNCHANGED)
    s = dpi / 25.4
    assert img.dtype == np.uint8 and img.ndim == 2
    assert img.shape == (round(m["page"]["height_mm"] * s), round(m["page"]["width_mm"] * s))
    assert abs(png_dpi(tmp_path / "t.png") - dpi) < 0.01
    assert m["outputs"] == [{"format": "png", "files": ["t.png"], "dpi": dpi}]
    seg, = m["segments"]
    # edges within half a pixel of k * pitch from the tape start pixel
    check_segment_raster(img, m, seg, s, ref="rounded")
    # and exactly at round(k * p * dpi / 25.4) from it (hard edges)
    X0 = round(seg["x_mm"] * s)
    row = img[int(sum(seg["band_y_mm"]) / 2 * s)]
    want = seq().window(777, 200)
    for k in range(1, 200):
        if want[k] != want[k - 1]:
            e = X0 + round(k * pitch * s)
            assert (row[e - 1] < 128) == bool(want[k - 1]) and (row[e] < 128) == bool(want[k])
    assert set(np.unique(img[round(seg["band_y_mm"][0] * s):round(seg["band_y_mm"][1] * s)])) \
        <= {0, 255}


def test_png_roll_pages_are_rotated(tmp_path):
    """roll:WxL: the physical page is W x L (portrait), the tape along L."""
    ok(["--length-mm", "300", "--page", "roll:40x200", "--dpi", "300", "-o", "r.png"],
       tmp_path)
    m = manifest_of(tmp_path / "r.png")
    assert m["page"]["rotated"] and m["pages"] == 2
    s = 300 / 25.4
    for sg, f in zip(m["segments"], m["files"]):
        img = cv2.imread(str(tmp_path / f), cv2.IMREAD_UNCHANGED)
        assert img.shape == (round(200 * s), round(40 * s))
        check_segment_raster(img, m, sg, s, ref="rounded")


def test_pdf_roll_pages_are_rotated(tmp_path):
    ok(["--length-mm", "300", "--page", "roll:40x200", "-o", "r.pdf"], tmp_path)
    m = manifest_of(tmp_path / "r.pdf")
    s = 300 / 25.4
    imgs = pdf_pages(tmp_path / "r.pdf", 300)
    assert len(imgs) == 2
    for sg in m["segments"]:
        check_segment_raster(imgs[sg["page"] - 1], m, sg, s)


# --------------------------------------------------------------- repair


def test_repair_patch_has_the_exact_bits_with_overlap(tmp_path):
    lo, hi, ov = 1234.4, 1300.2, 5.0
    ok(["--repair", str(lo), str(hi), "--overlap-mm", str(ov), "-o", "patch.pdf"], tmp_path)
    m = manifest_of(tmp_path / "patch.pdf")
    k0, k1 = math.floor(lo - ov), math.ceil(hi + ov)
    assert (m["kind"], m["start_bit"], m["end_bit"], m["bits"]) == ("repair", k0, k1, k1 - k0)
    assert m["repair"] == {"from_mm": lo, "to_mm": hi, "overlap_mm": ov}
    assert m["quiet_mm"] == 0
    seg, = m["segments"]
    s = 600 / 25.4
    img, = pdf_pages(tmp_path / "patch.pdf", 600)
    check_segment_raster(img, m, seg, s)
    # the marks at FROM and TO, above the band
    y = seg["strip_y_mm"][0] + 0.3
    row = img[int(y * s)]
    for c in (lo, hi):
        x = seg["x_mm"] + c - k0
        assert row[int(x * s)] < 128
    words = " ".join(w[0] for w in pdf_words(tmp_path / "patch.pdf", 1))
    assert "REPAIR PATCH for 1234.4-1300.2 mm" in words


def test_repair_patch_svg_and_pitch(tmp_path):
    lo, hi, ov, p = 10.3, 20.0, 2.0, 0.5
    ok(["--repair", str(lo), str(hi), "--overlap-mm", str(ov), "--pitch-mm", str(p),
        "--degree", "9", "--id", "7", "-o", "fix.svg"], tmp_path)
    m = manifest_of(tmp_path / "fix.svg")
    k0, k1 = math.floor((lo - ov) / p), math.ceil((hi + ov) / p)
    assert (m["start_bit"], m["end_bit"]) == (k0, k1)
    seg, = m["segments"]
    _, _, rects, _ = svg_rects(tmp_path / "fix.svg")
    got = np.zeros(k1 - k0, np.uint8)
    for x, y, w, h, kind in rects:
        if kind == "bar":
            ka = round((x - seg["x_mm"]) / p)
            got[ka:ka + round(w / p)] = 1
    assert np.array_equal(got, seq(9, 7).window(k0, k1 - k0))


# --------------------------------------------------------------- model


def _disjoint_y(a0, a1, b0, b1):
    return a1 <= b0 or a0 >= b1


@pytest.mark.parametrize("kw", [
    dict(bits=400),
    dict(length_mm=2000, page="A4"),
    dict(length_mm=900, page="roll:45x300", pitch_mm=0.6),
    dict(repair=(500.0, 620.0), page="Letter", height_mm=25),
])
def test_model_nothing_but_bars_in_any_band(kw):
    t = tp.plan(**kw)
    for pg in t.pages:
        items = [(r.x, r.y, r.x + r.w, r.y + r.h, r.kind) for s in pg.segments
                 for r in s.rects] + [(r.x, r.y, r.x + r.w, r.y + r.h, r.kind) for r in pg.rects]
        items += [(*x.bbox(), x.kind) for s in pg.segments for x in s.texts]
        items += [(*x.bbox(), x.kind) for x in pg.texts]
        for sg in pg.segments:
            for xa, ya, xb, yb, kind in items:
                if kind == "bar" and sg.band_y0 <= ya < sg.band_y1:
                    continue
                assert _disjoint_y(ya, yb, sg.band_y0 - 0.5, sg.band_y1 + 0.5), \
                    (kind, ya, yb, sg.band_y0, sg.band_y1)
            assert 0 <= sg.y0 and sg.y1 <= pg.height
            assert sg.x0 - sg.quiet_before >= 0
            assert sg.x0 + sg.bits * t.pitch + sg.quiet_after <= pg.width + 1e-9


def test_model_segments_cover_the_range_once():
    t = tp.plan(start=100, length_mm=3000, page="Letter", overlap_mm=3)
    segs = t.segments
    assert segs[0].start_bit == 100 and segs[-1].end_bit == 3100
    own = np.zeros(3000, int)
    for sg in segs:
        own[sg.start_bit - 100:sg.own_end_bit - 100] += 1
        np.testing.assert_array_equal(t.bits_of(sg), seq().window(sg.start_bit, sg.bits))
    assert (own == 1).all()
    assert all(sg.overlap_bits == 3 for sg in segs[:-1]) and segs[-1].overlap_bits == 0


def test_manifest_keys_and_size():
    t = tp.plan(page="roll:40x130")      # the whole default tape: hundreds of segments
    text = tp.manifest_text(t, ["x.pdf"], "pdf")
    assert len(text.encode()) < 60000    # plim-detect --tape reads at most 64 KiB
    m = json.loads(text)
    assert m["family"] == 16 and m["id"] == 0 and m["polynomial"] == "0x1002D"
    assert m["pitch_mm"] == 1.0 and m["start_bit"] == 0 and m["bits"] == 65535
    assert m["segment_count"] == len(t.segments) > 100
    seg = t.segments[5]
    assert seg.start_bit == m["first_segment_own_bits"] + 4 * m["segment_own_bits"]
    assert seg.page == 5 // m["rows_per_page"] + 1
    assert m["created_by"].startswith("plim tape")


# --------------------------------------------------------------- bad requests


@pytest.mark.parametrize("argv,words", [
    (["--pitch-mm", "0"], "greater than 0"),
    (["--pitch-mm", "-1"], "greater than 0"),
    (["--pitch-mm", "0.1"], "finer than the printer"),
    (["--pitch-mm", "0.3", "--min-feature-mm", "0.4"], "finer than the printer"),
    (["--start", "65500", "--bits", "100"], "past the end"),
    (["--degree", "7", "--bits", "128"], "past the end"),
    (["--start", "70000", "--bits", "10"], "--start"),
    (["--bits", "0"], "--bits"),
    (["--bits", "100", "-o", "t.jpg"], "unknown output format"),
    (["--bits", "100", "-o", "t"], "unknown output format"),
    (["--bits", "100", "--page", "roll:20x500"], "needs"),
    (["--bits", "100", "--page", "A4", "--height-mm", "190"], "needs"),
    (["--bits", "100", "--page", "roll:60x90"], "scale bar"),
    (["--bits", "100", "--page", "B5"], "--page"),
    (["--bits", "100", "--height-mm", "0"], "--height-mm"),
    (["--bits", "100", "--degree", "30"], "degree"),
    (["--bits", "100", "--id", "5000"], "ID"),
    (["--bits", "100", "-o", "t.png", "--dpi", "40"], "pixels per bit"),
    (["--bits", "100", "--label-every-mm", "2"], "--label-every-mm"),
    (["--repair", "100", "50"], "--repair"),
    (["--repair", "65530", "65600"], "--repair"),
    (["--repair", "10", "20", "--start", "5"], "--repair"),
    ([], "5080 mm"),                       # the whole 65.5 m tape on one PDF page
    (["--bits", "100", "-o", "nodir/t.pdf"], "no directory"),
])
def test_bad_request_one_line_exit_2_no_file(tmp_path, argv, words):
    if "-o" not in argv:
        argv = argv + ["-o", "t.pdf"]
    code, out, err = run(argv, tmp_path)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("plim tape: error: "), err
    assert words in err, err
    assert out == ""
    assert os.listdir(tmp_path) == []


def test_writer_failure_leaves_no_partial_file(tmp_path, monkeypatch):
    (tmp_path / "t.pdf").write_bytes(b"old")
    t = tp.plan(bits=300)

    def boom(*a, **k):
        raise RuntimeError("disk full")
    monkeypatch.setattr(tp, "manifest", boom)   # fails after the PDF is written
    with pytest.raises(RuntimeError):
        tp.write(t, str(tmp_path / "t.pdf"))
    assert os.listdir(tmp_path) == ["t.pdf"]
    assert (tmp_path / "t.pdf").read_bytes() == b"old"
    monkeypatch.undo()
    monkeypatch.setattr(tp, "raster_page", boom)
    with pytest.raises(RuntimeError):
        tp.write_png(t, str(tmp_path / "t.png"), 300)
    assert os.listdir(tmp_path) == ["t.pdf"]


# --------------------------------------------------------------- the sensor


def test_plim_detect_configured_from_the_manifest(tmp_path):
    """A row of the printed PNG (6 px per bit), read by plim-detect --tape
    MANIFEST: the position is the tape coordinate under the reference point."""
    if not (DETECT.is_file() and os.access(DETECT, os.X_OK)):
        pytest.skip(f"{DETECT.relative_to(ROOT)} is missing: run `make firmware` first")
    start, n, dpi = 20000, 300, 152.4
    ok(["--degree", "16", "--id", "3", "--start", str(start), "--bits", str(n),
        "--dpi", str(dpi), "-o", "t.png"], tmp_path)
    m = manifest_of(tmp_path / "t.png")
    img = cv2.imread(str(tmp_path / "t.png"), cv2.IMREAD_UNCHANGED)
    seg, = m["segments"]
    s = dpi / 25.4
    X0 = round(seg["x_mm"] * s)
    row = img[int(sum(seg["band_y_mm"]) / 2 * s)].astype(int) * 200 + 4000  # not saturated
    lines, want = [], []
    for off in (40, 333, 901):
        a = X0 + off
        lines.append(" ".join(map(str, row[a:a + 512])))
        want.append((start + (off + 256) / (s * 1.0)) * 1000.0)
    r = subprocess.run([str(DETECT), "--tape", str(tmp_path / "t.json")],
                       input="\n".join(lines) + "\n", capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0, r.stderr
    got = [json.loads(x) for x in r.stdout.splitlines() if x.strip()]
    assert len(got) == 3
    for g, w in zip(got, want):
        assert g["valid"], g
        assert abs(g["position_um"] - w) < 50, (g, w)


# --------------------------------------------------------------- the manifest is never silently wrong


def cli_run(argv, capsys):
    """`plim ARGV` through plim.cli.main: (code, stdout, stderr)."""
    from plim import cli

    out = io.StringIO()
    code = cli.main(argv, out=out)
    return code, out.getvalue(), capsys.readouterr().err


def test_same_tape_in_another_format_joins_the_manifest(tmp_path, capsys):
    base = ["tape", "--start", "300", "--bits", "120"]
    for out in ("x.pdf", "x.png", "x.svg"):
        code, _o, err = cli_run(base + ["-o", str(tmp_path / out), "--dpi", "300"], capsys)
        assert code == 0, err
    m = manifest_of(tmp_path / "x.pdf")
    assert m["outputs"] == [{"format": "pdf", "files": ["x.pdf"]},
                            {"format": "png", "files": ["x.png"], "dpi": 300.0},
                            {"format": "svg", "files": ["x.svg"]}]
    assert m["files"] == ["x.pdf", "x.png", "x.svg"]
    # the same format again replaces its own entry (here: another dpi)
    code, _o, err = cli_run(base + ["-o", str(tmp_path / "x.png"), "--dpi", "400"], capsys)
    assert code == 0, err
    m = manifest_of(tmp_path / "x.pdf")
    assert [o["format"] for o in m["outputs"]] == ["pdf", "svg", "png"]
    assert m["outputs"][-1]["dpi"] == 400.0
    # an output whose files are gone is no longer listed
    os.unlink(tmp_path / "x.svg")
    code, _o, err = cli_run(base + ["-o", str(tmp_path / "x.pdf")], capsys)
    assert code == 0, err
    assert manifest_of(tmp_path / "x.pdf")["files"] == ["x.png", "x.pdf"]


def test_manifest_of_another_tape_is_never_overwritten(tmp_path, capsys):
    code, _o, err = cli_run(["tape", "--bits", "120", "-o", str(tmp_path / "x.pdf")], capsys)
    assert code == 0, err
    before = (tmp_path / "x.json").read_bytes()
    code, out, err = cli_run(["tape", "--bits", "120", "--pitch-mm", "0.5", "-o",
                              str(tmp_path / "x.png")], capsys)
    assert code == 1 and out == ""
    assert err.count("\n") == 1 and err.startswith("plim tape: error: "), err
    assert str(tmp_path / "x.json") in err and "describes another tape" in err
    assert "pitch_mm 1.0 there, 0.5 here" in err and "--force" in err, err
    assert (tmp_path / "x.json").read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ["x.json", "x.pdf"]      # no x.png either
    # --force replaces it: the manifest then describes the new tape alone
    code, _o, err = cli_run(["tape", "--bits", "120", "--pitch-mm", "0.5", "-o",
                             str(tmp_path / "x.png"), "--force"], capsys)
    assert code == 0, err
    m = manifest_of(tmp_path / "x.png")
    assert m["pitch_mm"] == 0.5 and m["files"] == ["x.png"]


def test_a_json_that_is_no_manifest_is_never_overwritten(tmp_path, capsys):
    (tmp_path / "x.json").write_text('{"notes": "mine"}\n')
    code, _o, err = cli_run(["tape", "--bits", "120", "-o", str(tmp_path / "x.pdf")], capsys)
    assert code == 1 and "is not a tape manifest" in err and "\"notes\"" in err, err
    assert (tmp_path / "x.json").read_text() == '{"notes": "mine"}\n'
    assert not (tmp_path / "x.pdf").exists()


def test_manifest_before_outputs_joins_too(tmp_path, capsys):
    """A manifest written before "outputs" (one "format" and its "files")."""
    code, _o, err = cli_run(["tape", "--bits", "120", "-o", str(tmp_path / "x.pdf")], capsys)
    assert code == 0, err
    m = manifest_of(tmp_path / "x.pdf")
    del m["outputs"]
    m["format"] = "pdf"
    (tmp_path / "x.json").write_text(json.dumps(m))
    code, _o, err = cli_run(["tape", "--bits", "120", "-o", str(tmp_path / "x.svg")], capsys)
    assert code == 0, err
    m = manifest_of(tmp_path / "x.pdf")
    assert m["files"] == ["x.pdf", "x.svg"] and "format" not in m


# --------------------------------------------------------------- every text on the page

LAYOUTS = [
    ["--repair", "5250", "5300"],
    ["--repair", "10", "12", "--pitch-mm", "0.5"],
    ["--bits", "40"],
    ["--start", "65000", "--bits", "500"],
    ["--start", "5000", "--length-mm", "500", "--page", "roll:40x160"],
    ["--start", "5000", "--length-mm", "300", "--page", "roll:40x130"],
    ["--start", "60000", "--length-mm", "600", "--page", "A4"],
    ["--length-mm", "200", "--page", "Letter", "--degree", "24", "--start", "1600000",
     "--label-every-mm", "20"],
]


def expected_info(seg):
    return [tx.text for tx in seg.texts if tx.kind == "info"][0]


@pytest.mark.parametrize("argv", LAYOUTS, ids=[" ".join(a) for a in LAYOUTS])
def test_model_texts_lie_within_the_page(argv):
    t = tp.plan(**_plan_kw(argv))
    for pg in t.pages:
        texts = [tx for sg in pg.segments for tx in sg.texts] + pg.texts
        assert any(tx.kind == "caption" for tx in texts) or len(t.pages) == 1
        for tx in texts:
            x0, y0, x1, y1 = tx.bbox()
            assert 0 <= x0 and x1 <= pg.width and 0 <= y0 and y1 <= pg.height, tx
            assert tx.size >= tp.MIN_TEXT_SIZE
        for sg in pg.segments:
            assert sum(tx.kind == "info" for tx in sg.texts) == 1


def _parse(argv):
    ap = argparse.ArgumentParser(prog="plim")
    sub = ap.add_subparsers(dest="command")
    cmd_tape.register(sub)
    return ap.parse_args(["tape", *argv])


@pytest.mark.parametrize("argv", LAYOUTS[:5], ids=[" ".join(a) for a in LAYOUTS[:5]])
def test_pdf_words_lie_within_the_page_and_none_is_cut(tmp_path, argv):
    """pdftotext -bbox keeps only what is on the page: the info line of each
    segment and the scale bar caption come out whole, inside the page."""
    ok(argv + ["-o", "t.pdf"], tmp_path)
    m = manifest_of(tmp_path / "t.pdf")
    t = tp.plan(**_plan_kw(argv))
    for pg, (w_pt, h_pt) in zip(t.pages[:2], pdf_page_sizes(tmp_path / "t.pdf")[:2]):
        pw, ph = w_pt * 25.4 / 72, h_pt * 25.4 / 72
        words = pdf_words(tmp_path / "t.pdf", pg.number)
        for w, x0, y0, x1, y1 in words:
            assert -0.01 <= x0 and x1 <= pw + 0.01 and -0.01 <= y0 and y1 <= ph + 0.01, w
        text = " ".join(w for w, *_ in words)
        for sg in pg.segments:
            assert " ".join(expected_info(sg).split()) in text
        cap = [tx.text for tx in pg.texts if tx.kind == "caption"]
        for c in cap:
            assert " ".join(c.split()) in text
        if len(m["segments"] or []) <= 1:
            assert cap and "print at 100 %" in cap[0]


def _plan_kw(argv):
    a = _parse(argv + ["-o", "t.pdf"])
    return dict(degree=a.degree, ident=a.id, pitch_mm=a.pitch_mm, start=a.start, bits=a.bits,
                length_mm=a.length_mm, height_mm=a.height_mm, page=a.page,
                label_every_mm=a.label_every_mm,
                repair=tuple(a.repair) if a.repair else None, fmt="pdf")


def test_repair_patch_png_has_no_ink_at_the_page_edge(tmp_path):
    """The PNG of a repair patch: nothing touches the page's edges (text
    that ran off the page would be cut there)."""
    ok(["--repair", "5250", "5300", "-o", "p.png", "--dpi", "300"], tmp_path)
    img = cv2.imread(str(tmp_path / "p.png"), cv2.IMREAD_UNCHANGED)
    edge = int(round(1.0 * 300 / 25.4))         # 1 mm all round
    assert img[:, -edge:].min() == 255 and img[:, :edge].min() == 255
    assert img[:edge, :].min() == 255 and img[-edge:, :].min() == 255
