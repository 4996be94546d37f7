"""Every figure the README and docs/ quote comes from a result file a bench script wrote.

Convention (bench/results_io.py): a number is followed by its unit, if any, and then
``<!--r:FILE:KEY-->`` — FILE relative to ``bench/results/``, KEY a dot path into the JSON (list
items by index). Optionally ``KEY*SCALE`` (e.g. ``*1000`` for metres shown as mm); without it
the test also accepts the scale of the unit shown (mm, ms ×1000; cm, % ×100; µs ×1e6).

Checked here:
- every citation resolves to a number in a file written by ``results_io`` (with its meta);
- the number shown equals the file's value rounded to the digits shown;
- every number in docs/benchmarks.md (the "Benchmarks and figures" the README held), in the
  README's "Headline figures" section, and in any table holding a citation in the README or any
  docs/*.md (the firmware cross-check table in docs/architecture.md among them), carries a
  citation. Numbers in code spans (commands, options) are not figures. An uncited number
  fails, listed by file and line.

The same checks read README.md and every docs/*.md, each file on its own.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
RESULTS = ROOT / "bench" / "results"

CITE = re.compile(r"<!--r:([^:>]+):([^>*]+?)(?:\*([0-9.eE+-]+))?-->")
# a number as the README writes it: −0.049, 1,372,116, 3.8e-5, 1e-12, 0.25
# (not the 8 of "figure-8": a hyphen after a word is not a sign)
NUMBER = re.compile(r"(?<![\w.])(?<!\w[−-])[−-]?\d{1,3}(?:,\d{3})+(?:\.\d+)?(?![\w])"
                    r"|(?<![\w.])(?<!\w[−-])[−-]?\d+(?:\.\d+)?(?:[eE][−-]?\d+)?(?![\w.])")
UNIT_SCALE = {"mm": 1e3, "ms": 1e3, "cm": 1e2, "%": 1e2, "µs": 1e6, "us": 1e6}
SECTIONS = {"README.md": "## Headline figures"}
"""Files whose one section is checked whole (every number cited), by path from the root."""
WHOLE = {"docs/benchmarks.md"}
"""Files checked whole: the figures moved out of the README."""


def _files() -> list[Path]:
    """README.md and every docs/*.md."""
    return [README, *sorted(DOCS.glob("*.md"))]


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT))


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def test_the_checked_files_and_sections_exist() -> None:
    names = {_name(p) for p in _files()}
    assert set(SECTIONS) | WHOLE <= names, sorted(set(SECTIONS) | WHOLE - names)
    for name, section in SECTIONS.items():
        assert section in _lines(ROOT / name), f"{name} has no {section!r} section"


def _strip_code(line: str) -> str:
    return re.sub(r"`[^`]*`", lambda m: " " * len(m.group(0)), line)


def _parse_number(text: str) -> tuple[float, int]:
    """Value and decimals shown (of the mantissa, for 3.8e-5)."""
    t = text.replace("−", "-").replace(",", "")
    mant, _, exp = t.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return float(t), decimals if not exp else decimals - int(exp)


def _lookup(file: str, key: str) -> float:
    path = RESULTS / file
    assert path.is_file(), f"bench/results/{file} does not exist"
    data = json.loads(path.read_text())
    meta = data.get("meta") or {}
    assert {"commit", "date", "cores"} <= set(meta), f"{file} was not written by results_io"
    node = data
    for part in key.split("."):
        if isinstance(node, list):
            node = node[int(part)]
        else:
            assert isinstance(node, dict) and part in node, f"{file}: no key {key!r} (at {part!r})"
            node = node[part]
    assert isinstance(node, int | float) and not isinstance(node, bool), f"{file}:{key} is not a number"
    return float(node)


def _citations(path: Path) -> list[tuple[int, str, str, str, float | None, str]]:
    """(line, number shown, file, key, explicit scale, unit) for every citation in ``path``."""
    out = []
    for n, line in enumerate(_lines(path), start=1):
        for m in CITE.finditer(line):
            before = _strip_code(line[:m.start()])
            nums = list(NUMBER.finditer(before))
            assert nums, f"{_name(path)} line {n}: citation {m.group(0)} follows no number"
            last = nums[-1]
            unit = before[last.end():].strip().split(" ")[0] if before[last.end():].strip() else ""
            assert "|" not in before[last.end():], (_name(path), n, m.group(0),
                                                    "cited outside its number's cell")
            out.append((n, last.group(0), m.group(1), m.group(2),
                        float(m.group(3)) if m.group(3) else None, unit))
    return out


def _matches(shown: str, value: float, scale: float) -> bool:
    v, decimals = _parse_number(shown)
    x = value * scale
    return math.isclose(round(x, decimals), v, rel_tol=1e-9, abs_tol=10.0 ** -(decimals + 6)) \
        or abs(x - v) <= 0.5 * 10.0 ** -decimals * (1 + 1e-9)


@pytest.mark.parametrize("name", [_name(p) for p in _files()])
def test_every_citation_resolves_and_shows_its_value_rounded(name: str) -> None:
    cites = _citations(ROOT / name)
    if name in SECTIONS or name in WHOLE:
        assert cites, f"{name} cites no result file"
    wrong = []
    for n, shown, file, key, scale, unit in cites:
        value = _lookup(file, key)
        scales = [scale] if scale is not None else [1.0] + ([UNIT_SCALE[unit]] if unit in UNIT_SCALE else [])
        if not any(_matches(shown, value, s) for s in scales):
            wrong.append(f"{name} line {n}: shows {shown} {unit}, {file}:{key} = {value!r} (scales {scales})")
    assert not wrong, f"{name} figures differ from their result files:\n" + "\n".join(wrong)


def _checked_lines(path: Path) -> list[tuple[int, str]]:
    """The file's figures section (or all of it), and every table holding a citation."""
    lines = _lines(path)
    keep: set[int] = set()
    if _name(path) in WHOLE:
        keep = set(range(len(lines)))
    elif _name(path) in SECTIONS:
        section = SECTIONS[_name(path)]
        assert section in lines, f"{_name(path)} has no {section!r} section"
        start = lines.index(section)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        keep = set(range(start + 1, end))
    i = 0
    while i < len(lines):  # tables: runs of lines starting with '|'
        if lines[i].startswith("|"):
            j = i
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            if any(CITE.search(ln) for ln in lines[i:j]):
                keep.update(range(i, j))
            i = j
        else:
            i += 1
    return [(k + 1, lines[k]) for k in sorted(keep)]


def _uncited(line: str) -> list[str]:
    bare = _strip_code(line)
    cited_ends = set()
    for m in CITE.finditer(bare):
        nums = list(NUMBER.finditer(bare[:m.start()]))
        if nums:
            cited_ends.add(nums[-1].start())
    masked = CITE.sub(lambda m: " " * len(m.group(0)), bare)
    masked = re.sub(r"\]\([^)]*\)", lambda m: " " * len(m.group(0)), masked)  # link targets
    return [m.group(0) for m in NUMBER.finditer(masked) if m.start() not in cited_ends]


@pytest.mark.parametrize("name", [_name(p) for p in _files()])
def test_every_figure_in_the_figures_sections_and_measured_tables_is_cited(name: str) -> None:
    missing = []
    for n, line in _checked_lines(ROOT / name):
        if re.fullmatch(r"\|?[\s:|-]+\|?", line.strip() or "x"):
            continue  # a table's separator row
        nums = _uncited(line)
        if nums:
            missing.append(f"line {n}: {', '.join(nums)}   | {line.strip()[:100]}")
    assert not missing, (f"{name}: numbers without a result-file citation (cite them, put "
                         "commands in code spans, or remove them):\n" + "\n".join(missing))


def test_the_firmware_cross_check_table_is_backed() -> None:
    text = (DOCS / "architecture.md").read_text()
    assert "<!--r:firmware_crosscheck.json:" in text
    assert "<!--r:pid_firmware_crosscheck.json:" in text


@pytest.mark.parametrize(("shown", "value", "scale", "ok"), [
    ("0.7", 0.000746, 1e3, True), ("0.8", 0.000746, 1e3, False), ("1,372,116", 1372116.4, 1.0, True),
    ("3.8e-5", 3.84e-5, 1.0, True), ("1e-12", 9.74e-13, 1.0, True), ("−0.049", -0.04944, 1.0, True),
    ("2.2", 3.02, 100.0, False), ("0.25", 0.0025154, 100.0, True),
])
def test_smoke_the_rounding_rule(shown: str, value: float, scale: float, ok: bool) -> None:
    assert _matches(shown, value, scale) is ok
