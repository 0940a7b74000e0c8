"""The report's document: its blocks (:class:`Heading`, :class:`Text`, :class:`Items`,
:class:`Command`, :class:`TableBlock`, :class:`FigureBlock`, :class:`Contents`) and their two
renderers, Markdown (:func:`to_markdown`) and one self-contained HTML page (:func:`to_html`, with
coloured verdict cells and long tables folded behind their caption).

The modules that build report blocks (:mod:`~benchmarks.reporting.summary`, the report builder
:mod:`~benchmarks.reporting.builder`) import these; this module imports only the tables and the
verdicts, so no module that builds blocks is imported back.
"""

from __future__ import annotations

import base64
import html
import re
from collections.abc import Sequence
from dataclasses import dataclass

from benchmarks.reporting.stats import Verdict
from benchmarks.reporting.tables import Table


# The document: blocks rendered to Markdown and to HTML ---------------------------------------------
@dataclass(frozen=True)
class Heading:
    level: int
    text: str


@dataclass(frozen=True)
class Text:
    text: str


@dataclass(frozen=True)
class Items:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Command:
    text: str


@dataclass(frozen=True)
class TableBlock:
    table: Table


@dataclass(frozen=True)
class FigureBlock:
    name: str
    caption: str
    png: bytes


@dataclass(frozen=True)
class Contents:
    """Links to the report's sections."""

    sections: tuple[str, ...]
    levels: tuple[int, ...] = ()
    """Heading level of each section (2 when empty): deeper ones are indented under theirs."""

    def indents(self) -> tuple[int, ...]:
        return tuple(level - 2 for level in self.levels) if self.levels else (0,) * len(self.sections)


Block = Heading | Text | Items | Command | TableBlock | FigureBlock | Contents


def _anchor(text: str) -> str:
    return "".join(char if char.isalnum() else "-" for char in text.lower()).strip("-")


def to_markdown(blocks: Sequence[Block]) -> str:
    parts = []
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Text):
            parts.append(block.text + "\n")
        elif isinstance(block, Items):
            parts.append("".join(f"- {item}\n" for item in block.items))
        elif isinstance(block, Command):
            parts.append(f"    {block.text}\n")
        elif isinstance(block, Contents):
            parts.append(
                "".join(
                    f"{'  ' * indent}- [{section}](#{_anchor(section)})\n"
                    for section, indent in zip(block.sections, block.indents(), strict=True)
                )
            )
        elif isinstance(block, TableBlock):
            parts.append(
                f"*{block.table.caption}* (`tables/{block.table.name}.csv`, `.tex`)\n\n{block.table.markdown()}"
            )
        else:
            parts.append(
                f"![{block.name}](figures/{block.name}.png)\n\n*{block.caption}* ([SVG](figures/{block.name}.svg))\n"
            )
    return "\n".join(parts)


HTML_STYLE = """
body { font-family: 'DejaVu Sans', Arial, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1, h2, h3 { color: #123; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
.table { overflow-x: auto; margin: .5em 0 1.5em; }
table { border-collapse: collapse; font-size: 0.82em; }
th, td { border-bottom: 1px solid #ddd; padding: .25em .6em; text-align: left; vertical-align: top; }
thead th { border-bottom: 2px solid #444; background: #f4f6f8; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; }
figcaption, .caption { font-size: .9em; color: #444; }
pre { background: #f4f6f8; padding: .6em; overflow-x: auto; }
"""


def to_html(blocks: Sequence[Block], title: str) -> str:
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        f'<head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{HTML_STYLE}{verdict_style()}</style></head>",
        "<body>",
    ]
    for block in blocks:
        if isinstance(block, Heading):
            parts.append(f'<h{block.level} id="{_anchor(block.text)}">{html.escape(block.text)}</h{block.level}>')
        elif isinstance(block, Text):
            parts.append(f"<p>{html.escape(block.text)}</p>")
        elif isinstance(block, Items):
            parts.append("<ul>" + "".join(f"<li>{html.escape(item)}</li>" for item in block.items) + "</ul>")
        elif isinstance(block, Command):
            parts.append(f"<pre>{html.escape(block.text)}</pre>")
        elif isinstance(block, Contents):
            links = "".join(
                f'<li class="level-{indent}"><a href="#{_anchor(section)}">{html.escape(section)}</a></li>'
                for section, indent in zip(block.sections, block.indents(), strict=True)
            )
            parts.append(f'<nav><ul class="contents">{links}</ul></nav>')
        elif isinstance(block, TableBlock):
            parts.append(table_html(block.table))  # verdicts coloured, long tables folded
        else:
            data = base64.b64encode(block.png).decode("ascii")
            parts.append(
                f'<figure><img alt="{html.escape(block.name)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{html.escape(block.caption)}</figcaption></figure>"
            )
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"


# HTML finishing: coloured verdicts, folded long tables ------------------------------------------------
VERDICT_COLOURS = {
    Verdict.HOLDS: "#d8f0d8",
    Verdict.FAILS: "#f6d5d5",
    Verdict.INCONCLUSIVE: "#fbf0c8",
    Verdict.BUDGET_TOO_SMALL: "#e3e3f6",
    Verdict.FAILED_RUN: "#f3c6a5",
    Verdict.NOT_RUN: "#ececec",
}
FOLD_ROWS = 25
"""Tables with more rows than this are folded behind their caption in the HTML (``<details>``)."""


def verdict_class(verdict: Verdict) -> str:
    return "v-" + str(verdict).replace(" ", "-")


def verdict_style() -> str:
    """CSS of the coloured verdict cells."""
    return (
        "".join(
            f"td.{verdict_class(v)} {{ background: {colour}; font-weight: bold; }}\n"
            for v, colour in VERDICT_COLOURS.items()
        )
        + "details > summary { cursor: pointer; color: #124; margin: .3em 0; }\n"
        + ".contents .level-1 { margin-left: 1.5em; } .contents .level-2 { margin-left: 3em; font-size: .92em; }\n"
    )


_VERDICT_CELL = re.compile("<td>(" + "|".join(re.escape(html.escape(str(v))) for v in VERDICT_COLOURS) + ")</td>")


def table_html(table: Table) -> str:
    """A table's HTML with its verdict cells coloured, folded behind its caption when it is long."""
    body = _VERDICT_CELL.sub(
        lambda match: f'<td class="{verdict_class(Verdict(html.unescape(match[1])))}">{match[1]}</td>', table.html()
    )
    caption = html.escape(table.caption)
    rows = len(table.display)
    if rows > FOLD_ROWS:
        return (
            f'<details><summary class="caption">{caption} ({rows} rows: click to open)</summary>'
            f'<div class="table">{body}</div></details>'
        )
    return f'<p class="caption">{caption}</p><div class="table">{body}</div>'
