"""README, docs and code speak of the code only: no issue numbers or histories of runs; docs links resolve."""
from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[1]
CODE_DIRS = ("gt_ros", "gt_sim", "gt_ident", "gt_control", "gt_bringup", "gt_interfaces", "gt_unit", "gt_plant", "tests",
             "ros2_ws/tools")
SKIP = ("/.venv/", "/ros2_ws/build/", "/ros2_ws/install/", "/ros2_ws/log/")

#: (what it is, pattern). `#` followed by digits is an issue reference unless it is part of a word, a quoted
#: colour ("#123456"), an HTML entity, a URL fragment or path ("/#12"); noqa comments, shebangs and headings have no digit.
PATTERNS = (
    ("issue reference", re.compile(r"(?<![\w\"'&/=#])#\d+\b")),
    ("issue reference", re.compile(r"\b(issue|ticket)s?\s*(no\.?\s*)?#?\d", re.I)),
    ("history", re.compile(r"\bsessions?\s+\d", re.I)),
    ("history", re.compile(r"\b(earlier|previous|last|this|one|that|another) session\b", re.I)),
    ("history", re.compile(r"\bclosing note", re.I)),
    ("history", re.compile(r"\ban? (earlier|previous) (run|demo|soak)s?\b", re.I)),
    ("history", re.compile(r"\b(earlier|previous) (runs|demos)\b", re.I)),
    ("history", re.compile(r"\bwas found when\b", re.I)),
)


def _files() -> list[Path]:
    files = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    for d in CODE_DIRS:
        files += [p for p in sorted((ROOT / d).rglob("*.py")) if not any(s in str(p) for s in SKIP)]
    return [p for p in files if p.resolve() != Path(__file__).resolve()]


def hits(files: list[Path]) -> list[str]:
    out = []
    for p in files:
        for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            for what, pat in PATTERNS:
                m = pat.search(line)
                if m:
                    out.append(f"{p.relative_to(ROOT)}:{i}: {what}: {m.group(0)!r}")
                    break
    return out


def test_patterns_catch_histories_and_spare_code(tmp_path):
    bad = ["fixed in #12", "see issue 26", "as measured in session 3", "in an earlier run it",
           "closing note: done", "this was found when the soak ran", "of one session", "Issue #7"]
    good = ['color = "#1f77b4"', 'c = "#123456"', "x = 1  # noqa: E501", "#!/usr/bin/env python",
            "# Title", "## 3.5 Results", "[link](docs/x.md#section-2)", "&#123;", "http://h/#12"]
    f = tmp_path / "x.md"
    f.write_text("\n".join(bad + good) + "\n")
    found = _hits_of(f)
    assert [int(h.split(":")[1]) for h in found] == list(range(1, len(bad) + 1)), found


def _hits_of(p: Path) -> list[str]:
    out = []
    for i, line in enumerate(p.read_text().splitlines(), 1):
        if any(pat.search(line) for _, pat in PATTERNS):
            out.append(f"{p.name}:{i}")
    return out


def test_no_issue_numbers_or_histories():
    found = hits(_files())
    assert not found, "the code, docs and tests speak of the code only:\n" + "\n".join(found)


LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def broken_links() -> list[str]:
    out = []
    for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        text = re.sub(r"```.*?```", "", p.read_text(), flags=re.S)
        for m in LINK.finditer(text):
            target = m.group(1)
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("#"):
                continue                         # URL (http:, mailto:) or a fragment of this page
            path = unquote(target.split("#", 1)[0])
            if not (p.parent / path).exists():
                out.append(f"{p.relative_to(ROOT)}: {target}")
    return out


def test_relative_links_resolve():
    bad = broken_links()
    assert not bad, "links to files that do not exist:\n" + "\n".join(bad)
