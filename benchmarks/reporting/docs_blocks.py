"""Numbers in README.md and docs/ that cannot drift: marked blocks generated from a committed reference.

A generated block in a Markdown file reads

    <!-- aorbench:NAME [reference=paper_tables/FOLDER] -->
    ...what render_block(NAME) gives, never edited by hand...
    <!-- /aorbench:NAME -->

``python -m benchmarks.report --docs`` rewrites every block of README.md and docs/*.md from the
committed report it names (default :data:`REFERENCE`) or, for the verdict rules, from the code that
applies them; ``tests/test_docs.py`` fails when a block differs from what it renders, and when a
result number quoted outside the blocks (:func:`quoted_numbers`) appears in no committed reference.
Nothing here reads a results folder: a block is a function of committed files and of the code.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from pathlib import Path

from aorbench.errors import AorError
from benchmarks.reporting import tables, why

REFERENCE = Path("paper_tables/reference-paper-synth")
"""The committed report the answer comes from unless a block names another."""
REFERENCES_GLOB = "paper_tables/reference*"
"""Every committed reference: a result number quoted in the docs must appear in one of them."""
DOC_FILES = ("README.md", "docs/*.md")
NUMBER_CHECKED = ("README.md", "docs/results.md", "docs/statistics.md", "docs/gymnasium.md")
"""The documents whose result numbers (:data:`RESULT_NUMBER`) must come from a committed reference;
machine timings live in docs/cost.md and docs/performance.md, which this rule does not read."""

BLOCK = re.compile(
    r"<!-- aorbench:(?P<name>[a-z-]+)(?P<args>(?: [a-z]+=[^ >]+)*) -->\n(?P<body>.*?)<!-- /aorbench:(?P=name) -->",
    re.S,
)
RESULT_NUMBER = re.compile(r"(?<![\d.])0\.\d{3}(?![\d])")
"""An accuracy-like number as the report prints them: 0.ddd (a sign before it is not part of it)."""
_ANY_NUMBER = re.compile(r"(?<![\d.])\d+\.\d+")
_CELL_BORDER = re.compile(r"(?<!\\)\|")
"""A Markdown table's cell border: a pipe not escaped by a backslash."""


# Reading a committed report's tables --------------------------------------------------------------
def markdown_table(path: Path) -> tuple[list[str], list[list[str]]]:
    """The header and rows of the first Markdown table of ``path`` (a report's ``tables/NAME.md``)."""
    if not path.is_file():
        raise AorError(f"{path} is missing: the reference report it belongs to is not committed (or was renamed)")
    rows = [line for line in path.read_text().splitlines() if line.startswith("|")]
    # A cell's own pipe is escaped (\|, tables.Table.markdown): split on the others only.
    cells = [[cell.strip() for cell in _CELL_BORDER.split(line.strip()[1:-1])] for line in rows]
    if len(cells) < 2:
        raise AorError(f"{path} holds no Markdown table")
    return cells[0], [row for row in cells[2:]]


def render_table(header: list[str], rows: Iterable[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def select(header: list[str], rows: list[list[str]], columns: list[str]) -> tuple[list[str], list[list[str]]]:
    missing = [name for name in columns if name not in header]
    if missing:
        raise AorError(f"the reference table has no column {', '.join(missing)} (it has {', '.join(header)})")
    index = [header.index(name) for name in columns]
    return columns, [[row[i] for i in index] for row in rows]


def report_title(reference: Path) -> str:
    """``synth data set, paper profile`` from the report's first heading."""
    first = (reference / "report.md").read_text().splitlines()[0]
    return first.split(": ", 1)[1] if ": " in first else first.lstrip("# ")


def _seed_counts(seeds: list[str]) -> str:
    counts = sorted({int(value) for value in seeds if value.isdigit()})
    if not counts:
        return "seeds unknown"
    if len(counts) == 1:
        return f"{counts[0]} seed{'s' if counts[0] != 1 else ''} per configuration"
    return f"{counts[0]}-{counts[-1]} seeds per configuration, as the seeds column says"


def _budget(reference: Path) -> str:
    header, rows = markdown_table(reference / "tables" / "claims_summary.md")
    shares = sorted({row[header.index("budget")] for row in rows}, key=lambda text: float(text.rstrip("%") or 0))
    return shares[0] if len(shares) == 1 else f"{shares[0]}-{shares[-1]}"


# The blocks ---------------------------------------------------------------------------------------
def _where(reference: Path) -> str:
    """The reference's folder as the repository names it (``paper_tables/NAME/``, or a folder inside
    one, ``paper_tables/NAME/SUB/``)."""
    parts = reference.parts
    if "paper_tables" not in parts:
        return f"paper_tables/{reference.name}/"
    start = len(parts) - 1 - parts[::-1].index("paper_tables")
    return "/".join(parts[start:]) + "/"


def answer(reference: Path, options: dict[str, str]) -> str:
    """The leaderboard, trimmed to what a first reading needs, with its seeds and budget stated."""
    header, rows = markdown_table(reference / "tables" / "leaderboard_left.md")
    last_k = [name for name in header if name.startswith("k=")][-1]
    columns, chosen = select(header, rows, ["rank", "method", "seeds", last_k, "mean k=1..T", "95% CI"])
    seeds = [row[header.index("seeds")] for row in rows]
    one_seed = any(value == "1" for value in seeds)
    note = (
        f"From `{_where(reference)}` ({report_title(reference)}, left arm; "
        f"{_seed_counts(seeds)}; {_budget(reference)} of the papers' training budgets). Accuracy after k planned "
        "moves, mean ± std over seeds; the 95% t-interval of the mean over k = 1..T."
    )
    if one_seed:
        note += (
            " A row of one seed is a single draw, with no interval: descriptive, not a verdict (the claims and "
            "their verdicts are in the report)."
        )
    return render_table(columns, chosen) + "\n" + note + "\n"


def verdict_counts(reference: Path, options: dict[str, str]) -> str:
    """The report's verdict counts per paper, as committed."""
    header, rows = markdown_table(reference / "tables" / "verdict_counts.md")
    return render_table(header, rows) + f"\n({report_title(reference)}; `{_where(reference)}`.)\n"


WHY_BEST_COLUMNS = (
    "setting",
    "best learned planner (picked on validation)",
    "test accuracy at T",
    "random",
    "best blind (member: validation)",
    "label-free ceiling",
    "best − random [CI]",
    "verdict",
    "best − best blind [CI]",
)
"""The why-studies' per-setting table's columns the docs show (the pick is made on the validation split)."""
WHY_BEST_COLUMNS_BEFORE_VALIDATION = ("setting", "best learned planner", "accuracy at T", "random", "oracle (cheats)")
"""The same table in references built before the pick moved to the validation split (it picked on the test
split; shown as committed, with a note)."""


def why_best(reference: Path, options: dict[str, str]) -> str:
    """The why-studies' best learned planner per setting against random and the best blind policy, as
    committed; a reference whose runs logged no validation curve has no pick (its report says why)."""
    where = f"({report_title(reference)}; `{_where(reference)}`.)\n"
    path = reference / "tables" / "why_best_per_setting.md"
    if not path.is_file():
        return f"No planner picked: {why.NO_PICK} {where}"
    header, rows = markdown_table(path)
    if WHY_BEST_COLUMNS[1] in header:
        columns, chosen = select(header, rows, list(WHY_BEST_COLUMNS))
        return render_table(columns, chosen) + "\n" + where
    wanted = [*WHY_BEST_COLUMNS_BEFORE_VALIDATION, *(name for name in header if name.startswith("best − "))]
    columns, chosen = select(header, rows, wanted)
    note = "This reference predates the pick on the validation split: it picked on the test split (biased upward). "
    return render_table(columns, chosen) + "\n" + note + where


def verdict_rules(reference: Path, options: dict[str, str]) -> str:
    """The verdict rules as the report states them (from the code that applies them)."""
    return "".join(f"- {rule}\n" for rule in tables.verdict_rules_text())


def table(reference: Path, options: dict[str, str]) -> str:
    """One of the reference's tables as committed (``name=NAME``: ``tables/NAME.md``)."""
    if "name" not in options:
        raise AorError("block aorbench:table needs name=TABLE (a file tables/TABLE.md of the reference)")
    header, rows = markdown_table(reference / "tables" / f"{options['name']}.md")
    return render_table(header, rows) + f"\n(`{_where(reference)}tables/{options['name']}.md`.)\n"


ROOT_PACKAGES = ("aorbench", "aorgym", "data", "methods", "baselines", "benchmarks")
WINGS = (
    "benchmarks.definitions",
    "benchmarks.store",
    "benchmarks.running",
    "benchmarks.reporting",
    "benchmarks.perf",
)
"""Sub-packages of the harness drawn as one box each (every other module of ``benchmarks``, a command,
is its own)."""


def _box(module: str) -> str:
    parts = module.split(".")
    if parts[0] != "benchmarks":
        return parts[0]
    for wing in WINGS:
        if module == wing or module.startswith(wing + "."):
            return wing
    return module


def import_graph(reference: Path, options: dict[str, str]) -> str:
    """The project's imports between boxes (a top-level package, a harness wing, or a harness module),
    read from the code by grimp (import-linter's graph): one line per importer, and every circle."""
    import grimp

    graph = grimp.build_graph(*ROOT_PACKAGES)
    edges: dict[str, set[str]] = {}
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            a, b = _box(module), _box(imported)
            if a != b:
                edges.setdefault(a, set()).add(b)
    lines = [f"{a} -> {', '.join(sorted(b))}" for a, b in sorted(edges.items())]
    circles = sorted(f"{a} <-> {b}" for a in edges for b in edges[a] if a < b and a in edges.get(b, set()))
    lines += [f"circle: {circle}" for circle in circles] or ["no circle between boxes"]
    return "```\n" + "\n".join(lines) + "\n```\n"


BLOCKS: dict[str, Callable[[Path, dict[str, str]], str]] = {
    "imports": import_graph,
    "answer": answer,
    "table": table,
    "verdict-counts": verdict_counts,
    "why-best": why_best,
    "verdict-rules": verdict_rules,
}


def _arguments(text: str) -> dict[str, str]:
    return dict(item.split("=", 1) for item in text.split())


def render_block(name: str, arguments: str, root: Path) -> str:
    if name not in BLOCKS:
        raise AorError(f"unknown generated block aorbench:{name} (known: {', '.join(BLOCKS)})")
    options = _arguments(arguments)
    unknown = set(options) - {"reference", "name"}
    if unknown:
        raise AorError(f"block aorbench:{name}: unknown option {', '.join(sorted(unknown))}")
    return BLOCKS[name](Path(root) / options.get("reference", REFERENCE.as_posix()), options)


def rewrite(text: str, root: Path) -> str:
    """``text`` with every generated block rendered afresh."""

    def replace(match: re.Match[str]) -> str:
        body = render_block(match["name"], match["args"], root)
        return f"<!-- aorbench:{match['name']}{match['args']} -->\n{body}<!-- /aorbench:{match['name']} -->"

    return BLOCK.sub(replace, text)


def stale_blocks(text: str, root: Path) -> list[str]:
    """Names of the blocks of ``text`` whose body differs from what they render."""
    return [
        match["name"]
        for match in BLOCK.finditer(text)
        if match["body"] != render_block(match["name"], match["args"], root)
    ]


def doc_files(root: Path) -> list[Path]:
    root = Path(root)
    return sorted({path for pattern in DOC_FILES for path in root.glob(pattern) if path.is_file()})


def write_docs(root: Path) -> list[Path]:
    """Rewrite the generated blocks of README.md and docs/*.md under ``root``; return the files changed."""
    changed = []
    for path in doc_files(root):
        text = path.read_text()
        new = rewrite(text, root)
        if new != text:
            path.write_text(new)
            changed.append(path)
    return changed


# Quoted numbers -----------------------------------------------------------------------------------
def outside_blocks(text: str) -> str:
    return BLOCK.sub("", text)


def quoted_numbers(text: str) -> list[str]:
    """The result numbers (0.ddd) quoted in ``text`` outside its generated blocks."""
    return RESULT_NUMBER.findall(outside_blocks(text))


def reference_numbers(root: Path) -> set[str]:
    """Every number of the committed references' tables, figure data and reports, as the report
    rounds them (3 decimals): the numbers a document may quote."""
    found: set[str] = set()
    for folder in sorted(Path(root).glob(REFERENCES_GLOB)):
        for path in sorted(folder.rglob("*")):
            # README.md of a reference is written by hand: only what the report generated counts.
            if path.suffix not in (".md", ".csv") or not path.is_file() or path.name == "README.md":
                continue
            for token in _ANY_NUMBER.findall(path.read_text()):
                value = abs(float(token))
                found.add(token)
                if value < 1:
                    found.add(f"{value:.3f}")
    return found
