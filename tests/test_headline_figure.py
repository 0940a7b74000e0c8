"""The headline figure: learned planners, blind baselines and bounds by line style, each line its own colour."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import to_hex

from benchmarks.reporting import figures
from benchmarks.reporting.summary import HEADLINE


def _line(label: str, cheats: bool = False) -> figures.Line:
    x = np.arange(13)
    per_seed = np.vstack([0.4 + 0.01 * x, 0.42 + 0.01 * x])
    return figures.Line(label, figures.band(x, per_seed), cheats=cheats)


def test_kinds_of_the_leaderboard_entries():
    kinds = figures.line_kinds(HEADLINE)
    by_method = {entry.method: kinds[entry.label] for entry in figures.study_entries(HEADLINE)}
    assert by_method["td3_vtm"] == by_method["ppo_de"] == by_method["dql"] == figures.LEARNED
    assert by_method["random"] == by_method["sequential"] == by_method["random_full_move"] == figures.BLIND
    assert by_method["oracle"] == by_method["single_view"] == figures.BOUND


def test_every_line_has_its_own_colour_and_its_kinds_style():
    entries = figures.study_entries(HEADLINE)
    kinds = figures.line_kinds(HEADLINE)
    lines = [_line(entry.label, entry.cheats) for entry in entries]
    panels = [figures.Panel("left", "", tuple(lines)), figures.Panel("right", "", tuple(lines))]
    figure = figures.headline_figure(panels, kinds)
    for axis in figure.axes:
        drawn = [line for line in axis.get_lines() if line.get_xdata().size]
        assert len(drawn) == len(entries) >= 13
        colours = [to_hex(line.get_color()) for line in drawn]
        assert len(set(colours)) == len(colours), colours  # no two lines share a colour
        for line, entry in zip(drawn, entries, strict=True):
            expected = figures.LINE_KIND_STYLES[figures.BOUND if entry.cheats else kinds[entry.label]]
            assert line.get_linestyle() == expected, entry.label
        legend = [text.get_text() for text in axis.get_legend().get_texts()]
        headings = [text for text in legend if text.split(" (")[0] in figures.LINE_KIND_STYLES]
        assert headings == ["learned planners (solid)", "blind baselines (dashed)", "bounds (dotted)"]
    left, right = (sorted(to_hex(line.get_color()) for line in axis.get_lines()) for axis in figure.axes)
    assert left == right  # an entry keeps its colour across panels
