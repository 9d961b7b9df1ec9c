"""The repository stands alone: every reference in README.md and docs/*.md
resolves inside the checkout, every "docs/x.md §N" (or "docs/x.md section N"
in code) names a numbered heading that exists, no tracked file cites a
document that is not in the repository, and the licence the package
declares is the LICENSE file.

Paths under build/ and .venv/ are what `make` and the tools produce, so they
are accepted without a check; every other path must exist (a glob must
match something)."""

import glob
import os
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()

TOP_DIRS = ("docs", "firmware", "host", "tools", "tests", "mk")
BUILT = ("build/", ".venv/")

# a repository path written in prose or code: docs/x.md, firmware/src/, tests/firmware/test_*.c
PATH_RE = re.compile(r"(?<![\w./-])((?:%s)/[\w./*{},+-]*)" % "|".join(TOP_DIRS + ("build", r"\.venv")))
LINK_RE = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
HEADING_RE = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
NUMBERED_RE = re.compile(r"^(\d+(?:\.\d+)*)\.?\s")
DOC_CITE_RE = re.compile(r"(?<![\w./-])docs/([\w-]+\.md)`?")
NUM = r"\d+(?:\.\d+)?"
SECTION_RE = re.compile(r"§\s?(%s)(?:\s?[-–]\s?(%s))?" % (NUM, NUM))
# what may follow a doc path and still belong to its citation: "§3", "§2-4",
# "§3 (profiles), §4 and §5", "section 3", "sections 1, 2 and 7"
RANGE = r"(%s)(?:\s?[-–]\s?§?(%s))?" % (NUM, NUM)
CITE_HEAD_RE = re.compile(r"`?\s?(§\s?|sections?\s)" + RANGE)
CITE_MORE_RE = re.compile(r"(?:\s?\([^)]*\))?(?:,\s?|\s(?:and|or|to)\s)(§\s?|sections?\s)?" + RANGE)

# citations of a document that is not in the repository
FORBIDDEN = [
    (re.compile(r"(?<![A-Za-z])(?<!--source )SPEC(?![a-z])"), "SPEC"),
    (re.compile(r"shared\s+specification", re.I), "the shared specification"),
    (re.compile(r"\.\./shared\b|shared/reference"), "a path outside the checkout"),
    (re.compile(r"spec[_ ]vectors?", re.I), "spec vectors"),
]


def doc_files():
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))


def tracked_files():
    """Tracked text files, as relative paths (every file when there is no git)."""
    try:
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.strip()
        if Path(top).resolve() != ROOT:
            raise OSError("not a checkout of its own")
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        names = [n for n in out.split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        names = []
        for d, subdirs, files in os.walk(ROOT):
            rel = Path(d).relative_to(ROOT).as_posix()
            subdirs[:] = [s for s in subdirs if not (rel == "." and s in (".git", "build", ".venv"))]
            names += [(Path(rel) / f).as_posix() for f in files]
    texts = {}
    for n in names:
        p = ROOT / n
        if p.is_symlink() or not p.is_file():
            continue
        data = p.read_bytes()
        if b"\0" in data:
            continue
        texts[n] = data.decode("utf-8", errors="replace")
    return texts


def rel(p):
    return Path(p).relative_to(ROOT).as_posix()


def line_of(text, pos):
    return text.count("\n", 0, pos) + 1


def slug(heading):
    """The anchor a Markdown renderer gives a heading (GitHub's rule)."""
    h = re.sub(r"[`*_]", "", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", h).replace(" ", "-")


def headings(path):
    """(numbers of numbered headings, anchors of all headings) of a Markdown file."""
    numbers, anchors, seen = set(), set(), {}
    in_code = False
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else HEADING_RE.match(line)
        if not m:
            continue
        text = m.group(2)
        n = NUMBERED_RE.match(text)
        if n:
            numbers.add(n.group(1))
        s = slug(text)
        anchors.add(s if s not in seen else f"{s}-{seen[s]}")
        seen[s] = seen.get(s, 0) + 1
    return numbers, anchors


def expand_braces(p):
    m = re.search(r"\{([^{}]*)\}", p)
    if not m:
        return [p]
    return [x for alt in m.group(1).split(",")
            for x in expand_braces(p[:m.start()] + alt + p[m.end():])]


def path_problem(p):
    """None when the repository path exists (a glob: matches), else why not."""
    if p.startswith(BUILT) or p in ("build", ".venv"):
        return None
    for q in expand_braces(p):
        if any(c in q for c in "*?["):
            if not glob.glob(str(ROOT / q)):
                return f"`{p}` matches no file"
        elif not (ROOT / q).exists():
            return f"`{p}` does not exist"
    return None


def citations(text):
    """(doc name, section number, position) of every section cited after a
    docs/x.md path, and the positions of the § signs those citations use.
    After "§N" only "§M" continues the citation; after "sections N", also a
    bare "M"."""
    out, used = [], set()
    for m in DOC_CITE_RE.finditer(text):
        c = CITE_HEAD_RE.match(text, m.end())
        plural = bool(c) and c.group(1).startswith("sections")
        while c:
            if "§" in c.group(0):
                used.add(c.start() + c.group(0).index("§"))
            out += [(m.group(1), g, c.start(2)) for g in c.groups()[1:] if g]
            c = CITE_MORE_RE.match(text, c.end())
            if c and not c.group(1) and not plural:
                c = None
    return out, used


# ---------------------------------------------------------------- the checks

def doc_problems(doc, text):
    """Every broken reference in the Markdown text of `doc`, as 'file:line: why'."""
    problems = []
    name = rel(doc)
    for m in LINK_RE.finditer(text):
        target = m.group(1)
        if re.match(r"[a-z]+:", target):
            continue  # http:, https:, mailto:
        path, _, anchor = target.partition("#")
        dest = (doc.parent / path).resolve() if path else doc
        where = f"{name}:{line_of(text, m.start())}"
        if ROOT not in dest.parents and dest != ROOT:
            problems.append(f"{where}: link {target} leaves the repository")
        elif not dest.exists():
            problems.append(f"{where}: link {target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in headings(dest)[1]:
            problems.append(f"{where}: link {target}: no such heading")
    for m in PATH_RE.finditer(text):
        p = m.group(1).rstrip(".,;:")
        why = path_problem(p)
        if why:
            problems.append(f"{name}:{line_of(text, m.start())}: {why}")
    cited, used = citations(text)
    for m in SECTION_RE.finditer(text):
        if m.start() not in used:  # a bare §N: this document's own section
            cited += [(name, g, m.start()) for g in m.groups() if g]
    for target, number, pos in cited:
        path = ROOT / target if "/" in target else ROOT / "docs" / target
        where = f"{name}:{line_of(text, pos)}"
        if not path.exists():
            problems.append(f"{where}: cites {rel(path)}, which does not exist")
        elif number not in headings(path)[0]:
            problems.append(f"{where}: cites {rel(path)} §{number}: no such numbered heading")
    return problems


def reference_problems():
    """Every broken reference in README.md and docs/*.md."""
    return [p for doc in doc_files() for p in doc_problems(doc, doc.read_text(encoding="utf-8"))]


def code_citation_problems():
    """docs/x.md §N or 'docs/x.md section N' in any tracked file outside docs/."""
    problems = []
    for name, text in tracked_files().items():
        if name == THIS or name == "README.md" or (name.startswith("docs/") and name.endswith(".md")):
            continue  # reference_problems() reads the docs; this file's examples are made up
        for m in DOC_CITE_RE.finditer(text):
            if not (ROOT / "docs" / m.group(1)).exists():
                problems.append(f"{name}:{line_of(text, m.start())}: docs/{m.group(1)} does not exist")
        for doc, number, pos in citations(text)[0]:
            path = ROOT / "docs" / doc
            if path.exists() and number not in headings(path)[0]:
                problems.append(f"{name}:{line_of(text, pos)}: docs/{doc} has no section {number}")
    return problems


def outside_citations():
    found = []
    for name, text in tracked_files().items():
        if name == THIS:
            continue
        for rx, what in FORBIDDEN:
            for m in rx.finditer(text):
                found.append(f"{name}:{line_of(text, m.start())}: {what}: "
                             f"{text[max(0, m.start() - 30):m.end() + 30]!r}")
    return found


def test_doc_references_resolve():
    problems = reference_problems()
    assert not problems, "\n".join(problems)


def test_code_cites_existing_doc_sections():
    problems = code_citation_problems()
    assert not problems, "\n".join(problems)


def test_no_file_cites_a_document_outside_the_repository():
    found = outside_citations()
    assert not found, "\n".join(found)


def test_licence_is_the_license_file():
    lic = ROOT / "LICENSE"
    assert lic.is_file(), "LICENSE is missing"
    text = lic.read_text(encoding="utf-8")
    assert text.startswith("MIT License\n")
    assert "Copyright (c) 2026 The PLIM project contributors" in text
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "host" / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"
    files = project.get("license-files", [])
    assert files, "host/pyproject.toml names no license-files"
    for f in files:
        p = ROOT / "host" / f
        assert p.is_file() and p.read_text(encoding="utf-8") == text, \
            f"host/{f} is not the LICENSE at the top"


def test_readme_starts_with_make_demo_and_make_test():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"(?:^ {4}\S.*\n)+", text, re.M).group(0)
    assert block.split() == ["make", "demo", "make", "test"]


# ---------------------------------------------------------------- the checker itself

def test_the_checks_catch_what_they_are_for():
    """Each kind of broken reference is reported (on text, not the tree)."""
    assert path_problem("docs/conventions.md") is None
    assert path_problem("tests/firmware/test_*.c") is None
    assert path_problem("build/anything/at/all") is None
    assert "does not exist" in path_problem("docs/nowhere.md")
    assert "matches no file" in path_problem("tests/firmware/nothing_*.c")
    cited, used = citations("see `docs/conventions.md` §3 (frames), §4 and §8.2; "
                            "docs/sensor.md section 6; docs/a.md sections 1, 2 and 7; "
                            "docs/b.md §2-4. Then §9 alone.")
    assert [(d, n) for d, n, _ in cited] == [
        ("conventions.md", "3"), ("conventions.md", "4"), ("conventions.md", "8.2"),
        ("sensor.md", "6"), ("a.md", "1"), ("a.md", "2"), ("a.md", "7"),
        ("b.md", "2"), ("b.md", "4")]
    assert len(used) == 4  # the § of §3, §4, §8.2 and §2-4, not the bare §9
    numbers, anchors = headings(ROOT / "docs" / "conventions.md")
    assert {"1", "4", "8", "8.4"} <= numbers and "9" not in numbers
    assert slug("Findings: real bugs (all fixed)") == "findings-real-bugs-all-fixed"
    for rx, _ in FORBIDDEN[:2]:
        assert not rx.search("plim-sensor --source SPEC [--rate HZ]")
    assert FORBIDDEN[0][0].search("as in " + "SPEC" + " section 3")
    assert FORBIDDEN[1][0].search("the shared " + "specification")


def test_broken_references_in_a_doc_are_reported():
    doc = ROOT / "docs" / "conventions.md"  # its headings stand for the bare § below
    text = ("[a](sensor.md) [b](nowhere.md) [c](reliability.md#fault-list) [d](sensor.md#no-such)\n"
            "[e](../../outside.md) [f](https://example.org/x.md) [g](#3-line-profiles-frames-and-the-reported-position)\n"
            "`docs/sensor.md` and `host/plim/nothing.py`, `build/made/by/make`, `tests/host/test_*.py`\n"
            "`docs/conventions.md` §3 and §9; docs/detector.md §1; here §8.1 and §12\n")
    problems = [p.split(": ", 1)[1] for p in doc_problems(doc, text)]
    assert problems == [
        "link nowhere.md: no such file",
        "link sensor.md#no-such: no such heading",
        "link ../../outside.md leaves the repository",
        "`host/plim/nothing.py` does not exist",
        "cites docs/conventions.md §9: no such numbered heading",
        "cites docs/detector.md §1: no such numbered heading",
        "cites docs/conventions.md §12: no such numbered heading",
    ]
