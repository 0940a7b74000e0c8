"""Every figure of the papers' experiments, drawn from stored results in one style.

A study of :data:`benchmarks.definitions.studies.STUDIES` says what its figure shows (``plot``) and which
configurations it needs; this module turns the stored runs into the figure:

- ``accuracy`` / ``entropy``: the metric against the number of planned moves k, one line per
  entry, one panel per arm (and per ``Entry.group``, e.g. TD3 fig. 8's capacities K);
- ``curve``: a training-record column against the training step (PPO fig. 3's sigma-bar with its
  bounds, E-TRPO fig. 2's average reward);
- ``track``: the belief evolution along one test track, from a stored TD3-VTM policy rolled on
  the data set again (TD3 fig. 7).

Every line is the mean over seeds; the light band is +-1 standard deviation over seeds (as the
papers draw it) and the dark band the 95% t-interval of the mean (:mod:`benchmarks.reporting.stats`).
Figures are written as PNG and SVG with fixed metadata and hash salt, so rebuilding from the
same results gives the same bytes.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib
import numpy as np
import pandas as pd
import seaborn
import torch
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from aorbench.env import ViewpointPlanningVecEnv
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import Policy
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog, studies
from benchmarks.definitions.studies import ResolvedEntry, Study
from benchmarks.reporting import stats, tables
from benchmarks.reporting.claims import CLAIMS, SIGMA, SIGMA_BOUNDS, resolve_variant
from benchmarks.store.results import ResultTables, StoredResults

STYLE: dict[str, object] = {
    **seaborn.axes_style("whitegrid"),
    **seaborn.plotting_context("paper", font_scale=1.1),
    "font.family": "DejaVu Sans",
    "svg.hashsalt": "aorbench",
    "svg.fonttype": "path",
    "savefig.dpi": 130,
    "legend.frameon": True,
}
"""One style for every figure of the report."""
COLORS = seaborn.color_palette("colorblind", 10)
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
LINESTYLES = ("-", "--", "-.", ":")
CHEAT_COLOR = "0.45"
STD_ALPHA = 0.12
CI_ALPHA = 0.30

MAX_CURVE_POINTS = 200
"""Training curves logged at more steps are drawn (and summarised) at this many evenly spaced steps."""
CURVE_BOUNDS: dict[str, tuple[str, str]] = {SIGMA: SIGMA_BOUNDS}
"""Training-curve columns drawn with their bounds (PPO-DE eq. 8's sigma_L(t), sigma_H(t)); the
bounds are a schedule of the training time, drawn once per panel."""
METRIC_AXIS = {
    "accuracy": "recognition accuracy",
    "entropy": "belief entropy (nats)",
    "sigma_bar": "mean policy std sigma-bar (joint units)",
    "episode_reward": "reward per episode",
    "average_reward": "average reward per episode",
}
BAND_NOTE = (
    "Lines: mean over seeds; light band: ±1 std over seeds (as in the papers); dark band: 95% t-interval of the "
    f"mean. Training curves logged at more than {MAX_CURVE_POINTS} steps are drawn at {MAX_CURVE_POINTS} evenly "
    "spaced ones."
)


# Seed statistics -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Band:
    """One statistic over seeds at each x."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    """Sample std over seeds (NaN for one seed)."""
    ci_low: np.ndarray
    ci_high: np.ndarray
    n_seeds: int


def band(x: np.ndarray, per_seed: np.ndarray) -> Band:
    """Mean, std and t-interval of the mean over the rows (seeds) of ``per_seed`` (seeds x points)."""
    values = np.asarray(per_seed, dtype=np.float64)
    low, high = stats.mean_ci(values, axis=0)
    std = values.std(axis=0, ddof=1) if values.shape[0] > 1 else np.full(values.shape[1], math.nan)
    return Band(np.asarray(x), values.mean(axis=0), std, low, high, int(values.shape[0]))


@dataclass(frozen=True)
class Line:
    """One entry of a figure: its legend label and its band."""

    label: str
    band: Band
    cheats: bool = False
    reference: bool = False
    """A bound: drawn thin and dotted without bands, outside the style cycle of the entries."""


@dataclass(frozen=True)
class Panel:
    """One axes: the lines of one arm (and one group of entries)."""

    arm: str
    group: str
    lines: tuple[Line, ...]

    @property
    def title(self) -> str:
        return f"{self.arm} arm" + (f", {self.group}" if self.group else "")


@dataclass(frozen=True)
class FigureOutput:
    """A drawn figure (or why it is not), with the numbers it plots."""

    name: str
    """File stem, the study's name."""
    study: Study
    caption: str
    png: bytes | None
    svg: bytes | None
    data: pd.DataFrame | None
    """One row per plotted point: study, arm, group, label, method, variant, x, n_seeds, mean, std, ci_low, ci_high."""
    missing: tuple[str, ...]
    """Entries (and arms) without stored runs."""
    unavailable: str | None = None
    """Why nothing could be drawn (None if drawn)."""


# Entries -------------------------------------------------------------------------------------------
def method_cheats(method: str) -> bool:
    """Whether ``method`` is marked as cheating (the oracle); methods not registered here do not."""
    return catalog.is_available(method) and catalog.get_entry(method).cheats


def study_entries(study: Study) -> tuple[ResolvedEntry, ...]:
    """The study's entries with variants resolved (as :func:`benchmarks.definitions.studies.resolve`), also
    for methods not registered here; open studies add every registered method no study names."""
    resolved = []
    for entry in study.entries:
        cheats = method_cheats(entry.method)
        label = entry.label if not cheats or "cheat" in entry.label.lower() else f"{entry.label} (cheats)"
        resolved.append(
            ResolvedEntry(entry.method, resolve_variant(entry.method, entry.variant), label, entry.group, cheats)
        )
    if study.open_to_new_methods:
        for name in sorted(set(catalog.learning_method_names()) - studies.methods_named_by_studies()):
            variant = resolve_variant(name, None)
            resolved.append(
                ResolvedEntry(name, variant, studies.readable_label(name, variant), "", method_cheats(name))
            )
    return tuple(resolved)


def _panel_keys(entries: Sequence[ResolvedEntry], arms: Sequence[str]) -> list[tuple[str, str]]:
    """(arm, group) of every panel, row-major: one row per arm, one column per group."""
    groups = list(dict.fromkeys(entry.group for entry in entries))
    return [(arm, group) for arm in arms for group in groups]


def _n_columns(entries: Sequence[ResolvedEntry], arms: Sequence[str]) -> int:
    """One column per group; a figure without groups puts its arms side by side."""
    n_groups = len(dict.fromkeys(entry.group for entry in entries))
    return len(arms) if n_groups == 1 else n_groups


def _missing_name(entry: ResolvedEntry, arm: str) -> str:
    return f"{entry.label} ({entry.method}/{entry.variant}, {arm} arm)"


def _data_rows(study: Study, arm: str, group: str, entry: ResolvedEntry, line: Line) -> pd.DataFrame:
    b = line.band
    return pd.DataFrame(
        {
            "study": study.name,
            "arm": arm,
            "group": group,
            "label": line.label,
            "method": entry.method,
            "variant": entry.variant,
            "x": b.x,
            "n_seeds": b.n_seeds,
            "mean": b.mean,
            "std": b.std,
            "ci_low": b.ci_low,
            "ci_high": b.ci_high,
        }
    )


def per_k_panels(
    study: Study, tables: ResultTables, arms: Sequence[str], metric: str
) -> tuple[list[Panel], pd.DataFrame, list[str]]:
    """``metric`` (accuracy or entropy) against k, one panel per (arm, group)."""
    entries = study_entries(study)
    panels, frames, missing = [], [], []
    for arm, group in _panel_keys(entries, arms):
        lines = []
        for entry in (e for e in entries if e.group == group):
            runs = tables.runs_of(entry, arm)
            if runs.empty:
                missing.append(_missing_name(entry, arm))
                continue
            matrix = runs.pivot_table(index="seed", columns="k", values=metric, aggfunc="first").dropna(axis=1)
            line = Line(entry.label, band(matrix.columns.to_numpy(), matrix.to_numpy()), cheats=entry.cheats)
            lines.append(line)
            frames.append(_data_rows(study, arm, group, entry, line))
        panels.append(Panel(arm, group, tuple(lines)))
    return panels, _concat(frames), missing


def _curve_matrix(curves: dict[int, pd.DataFrame], metric: str) -> pd.DataFrame | None:
    """seeds x steps of ``metric`` over the steps every seed that logs it logged (at most
    :data:`MAX_CURVE_POINTS`, evenly spaced, first and last kept); None if never logged."""
    series = {seed: frame[metric].dropna() for seed, frame in sorted(curves.items()) if metric in frame}
    if not series:
        return None
    matrix = pd.DataFrame(series).T.dropna(axis=1)
    if matrix.shape[1] > MAX_CURVE_POINTS:
        matrix = matrix.iloc[:, np.unique(np.linspace(0, matrix.shape[1] - 1, MAX_CURVE_POINTS).round().astype(int))]
    return matrix if matrix.shape[1] else None


def curve_metrics(study_list: Sequence[Study]) -> tuple[str, ...]:
    """Every training-curve column the figures of ``study_list`` draw (their metrics and bounds)."""
    metrics = [study.curve_metric for study in study_list if study.plot == "curve" and study.curve_metric]
    return tuple(dict.fromkeys([*metrics, *(bound for metric in metrics for bound in CURVE_BOUNDS.get(metric, ()))]))


def _bound_lines(curves: dict[int, pd.DataFrame], metric: str) -> list[Line]:
    """The bounds of ``metric`` (:data:`CURVE_BOUNDS`) that ``curves`` log, as reference lines."""
    lines = []
    for bound in CURVE_BOUNDS.get(metric, ()):
        matrix = _curve_matrix(curves, bound)
        if matrix is not None:
            lines.append(Line(bound, band(matrix.columns.to_numpy(), matrix.to_numpy()), reference=True))
    return lines


def curve_panels(
    study: Study, tables: ResultTables, arms: Sequence[str]
) -> tuple[list[Panel], pd.DataFrame, list[str]]:
    """The study's training-curve column against the step, one panel per (arm, group); a column
    with bounds (:data:`CURVE_BOUNDS`) also draws them, from the first entry of the panel that logs them."""
    metric = study.curve_metric
    entries = study_entries(study)
    panels, frames, missing = [], [], []
    for arm, group in _panel_keys(entries, arms):
        lines, bounds = [], []
        for entry in (e for e in entries if e.group == group):
            curves = tables.curves_of(entry, arm)
            matrix = _curve_matrix(curves, metric)
            if matrix is None:
                has_runs = not tables.runs_of(entry, arm).empty
                missing.append(_missing_name(entry, arm) + (f": its curves lack {metric}" if has_runs else ""))
                continue
            line = Line(entry.label, band(matrix.columns.to_numpy(), matrix.to_numpy()), cheats=entry.cheats)
            lines.append(line)
            frames.append(_data_rows(study, arm, group, entry, line))
            if not bounds:
                bounds = _bound_lines(curves, metric)
                frames += [_data_rows(study, arm, group, entry, bound) for bound in bounds]
        panels.append(Panel(arm, group, (*lines, *bounds)))
    return panels, _concat(frames), missing


def _concat(frames: list[pd.DataFrame]) -> pd.DataFrame:
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


# Drawing -------------------------------------------------------------------------------------------
def _uses_log_scale(panels: Sequence[Panel]) -> bool:
    values = np.concatenate([line.band.mean for panel in panels for line in panel.lines] or [np.ones(1)])
    values = values[np.isfinite(values)]
    return bool(values.size and values.min() > 0 and values.max() / values.min() > 100)


LEGEND_INSIDE_LINES = 6
"""A panel with more lines puts its legend beside the axes, where it hides none of them."""


def draw_panels(
    panels: Sequence[Panel], n_columns: int, xlabel: str, ylabel: str, log_y: bool = False, integer_x: bool = False
) -> Figure:
    """Lines with std and CI bands, one legend per panel; panels share the y axis."""
    n_rows = math.ceil(len(panels) / n_columns)
    with matplotlib.rc_context(STYLE):
        figure = Figure(figsize=(4.6 * n_columns, 3.4 * n_rows), layout="constrained")
        axes = figure.subplots(n_rows, n_columns, squeeze=False, sharey=True)
        for axis in axes.flat[len(panels) :]:
            axis.set_visible(False)
        for axis, panel in zip(axes.flat, panels, strict=False):
            style_index = 0
            for line in panel.lines:
                b = line.band
                if line.reference:
                    axis.plot(b.x, b.mean, color="0.3", linestyle=":", linewidth=1.0, label=line.label)
                    continue
                color = CHEAT_COLOR if line.cheats else COLORS[style_index % len(COLORS)]
                linestyle = "--" if line.cheats else LINESTYLES[(style_index // len(COLORS)) % len(LINESTYLES)]
                marker = MARKERS[style_index % len(MARKERS)] if b.x.size <= 25 else None
                style_index += 1
                axis.plot(
                    b.x,
                    b.mean,
                    color=color,
                    linestyle=linestyle,
                    marker=marker,
                    markersize=3.5,
                    linewidth=1.5,
                    label=f"{line.label} (n={b.n_seeds})",
                )
                if b.n_seeds > 1:
                    axis.fill_between(b.x, b.mean - b.std, b.mean + b.std, color=color, alpha=STD_ALPHA, linewidth=0)
                    axis.fill_between(b.x, b.ci_low, b.ci_high, color=color, alpha=CI_ALPHA, linewidth=0)
            axis.set_title(panel.title)
            axis.set_xlabel(xlabel)
            axis.set_ylabel(ylabel)
            axis.yaxis.set_tick_params(labelleft=True)
            if integer_x:
                axis.xaxis.set_major_locator(MaxNLocator(integer=True))
            if log_y:
                axis.set_yscale("log")
            if panel.lines and integer_x and len(panel.lines) <= LEGEND_INSIDE_LINES:
                axis.legend(fontsize="x-small", loc="best")
            elif panel.lines:  # long training curves: "best" is slow to place, so beside the axes
                axis.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
            else:
                axis.text(0.5, 0.5, "not run", ha="center", va="center", transform=axis.transAxes, color="0.4")
    return figure


def render(figure: Figure) -> tuple[bytes, bytes]:
    """PNG and SVG bytes with fixed metadata (no dates, fixed SVG ids); the layout is computed
    once, for the PNG, and kept for the SVG."""
    with matplotlib.rc_context(STYLE):
        png, svg = io.BytesIO(), io.BytesIO()
        figure.savefig(png, format="png", metadata={"Software": None})
        figure.set_layout_engine("none")
        figure.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
    return png.getvalue(), svg.getvalue()


def _caption(study: Study, missing: Sequence[str]) -> str:
    caption = f"{study.caption}. {BAND_NOTE}"
    if missing:
        caption += f" Not run: {'; '.join(missing)}."
    return caption


def _unique(names: Sequence[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(names))


def study_figure(study: Study, tables: ResultTables, arms: Sequence[str]) -> FigureOutput:
    """The figure of an ``accuracy``, ``entropy`` or ``curve`` study."""
    if study.plot in ("accuracy", "entropy"):
        panels, data, missing = per_k_panels(study, tables, arms, study.plot)
        xlabel, ylabel = "planned moves k (k = 0: the first view alone)", METRIC_AXIS[study.plot]
    elif study.plot == "curve":
        panels, data, missing = curve_panels(study, tables, arms)
        xlabel, ylabel = (
            "training step (as logged by the method)",
            METRIC_AXIS.get(study.curve_metric, study.curve_metric),
        )
    else:
        raise ValueError(f"study {study.name} plots {study.plot!r}, not a per-k or curve figure")
    missing = _unique(missing)
    drawn_arms = [arm for arm in arms if any(panel.lines for panel in panels if panel.arm == arm)]
    if not drawn_arms:
        return FigureOutput(study.name, study, study.caption, None, None, None, missing, "no stored runs")
    panels = [panel for panel in panels if panel.arm in drawn_arms]
    figure = draw_panels(
        panels,
        _n_columns(study_entries(study), drawn_arms),
        xlabel,
        ylabel,
        log_y=study.plot == "curve" and _uses_log_scale(panels),
        integer_x=study.plot != "curve",
    )
    png, svg = render(figure)
    return FigureOutput(study.name, study, _caption(study, missing), png, svg, data, missing)


# The example track (TD3 fig. 7) ----------------------------------------------------------------------
@dataclass(frozen=True)
class TrackRollout:
    """One policy rolled from the first frame (in time) of every test track of one arm."""

    arm: str
    beliefs: np.ndarray
    """(T+1, tracks, M) fused belief after k moves."""
    positions: np.ndarray
    """(T+1, tracks) joint position of the view after k moves."""
    labels: np.ndarray
    """(tracks,) true object of each track."""
    track_ids: np.ndarray

    def example(self) -> int:
        """The track whose true-object belief rises most from k = 0 to k = T (lowest id on ties)."""
        tracks = np.arange(self.labels.size)
        rise = self.beliefs[-1, tracks, self.labels] - self.beliefs[0, tracks, self.labels]
        return int(np.lexsort((self.track_ids, -rise))[0])


@torch.no_grad()
def roll_tracks(policy: Policy, tracks: TrackSet, eval_config: EvalConfig) -> TrackRollout:
    """Roll ``policy`` under the evaluation protocol from each track's first frame in time (the one
    evaluator, observing every step)."""
    first_in_time = np.array(
        [
            int(start + np.argmin(tracks.frame_id[start : start + length]))
            for start, length in zip(tracks.track_start.tolist(), tracks.track_length.tolist(), strict=True)
        ]
    )
    beliefs: list[list[np.ndarray]] = [[] for _ in range(eval_config.horizon + 1)]
    positions: list[list[np.ndarray]] = [[] for _ in range(eval_config.horizon + 1)]

    def observe(k: int, env: ViewpointPlanningVecEnv, rows: slice) -> None:
        beliefs[k].append(env.belief.numpy().copy())
        positions[k].append(env.position.numpy().copy())

    evaluate(policy, tracks, eval_config, starts=torch.from_numpy(first_in_time), observer=observe)
    beliefs = [np.concatenate(per_k) for per_k in beliefs]
    positions = [np.concatenate(per_k) for per_k in positions]
    return TrackRollout(
        tracks.arm, np.stack(beliefs), np.stack(positions), tracks.track_label.numpy(), np.asarray(tracks.track_id)
    )


def track_figure(
    study: Study, rollouts: Sequence[TrackRollout], seed_of: dict[str, int], missing: Sequence[str]
) -> FigureOutput:
    """Per arm: the fused belief of the true object and its strongest rivals, and the planned views."""
    if not rollouts:
        return FigureOutput(
            study.name, study, study.caption, None, None, None, tuple(missing), "no stored policy to roll"
        )
    frames = []
    with matplotlib.rc_context(STYLE):
        figure = Figure(figsize=(9.2, 3.3 * len(rollouts)), layout="constrained")
        axes = figure.subplots(len(rollouts), 2, squeeze=False)
        for (belief_axis, view_axis), rollout in zip(axes, rollouts, strict=True):
            index = rollout.example()
            label = int(rollout.labels[index])
            beliefs = rollout.beliefs[:, index, :]
            ks = np.arange(beliefs.shape[0])
            rivals = [int(o) for o in np.argsort(-beliefs.max(axis=0), kind="stable") if o != label][:3]
            belief_axis.plot(
                ks, beliefs[:, label], color=COLORS[0], marker="o", linewidth=2.0, label=f"true object {label}"
            )
            for number, rival in enumerate(rivals, start=1):
                belief_axis.plot(
                    ks, beliefs[:, rival], color=COLORS[number], marker=".", linewidth=1.0, label=f"object {rival}"
                )
            belief_axis.set_ylim(-0.02, 1.02)
            belief_axis.set_xlabel("planned moves k")
            belief_axis.xaxis.set_major_locator(MaxNLocator(integer=True))
            belief_axis.set_ylabel("fused belief P(o | views)")
            belief_axis.set_title(
                f"{rollout.arm} arm, test track {rollout.track_ids[index]} (seed {seed_of[rollout.arm]})"
            )
            belief_axis.legend(fontsize="x-small", loc="best")
            offsets = rollout.positions[:, index] - rollout.positions[0, index]
            view_axis.plot(ks, offsets, color=COLORS[0], marker="o", linewidth=1.5)
            view_axis.set_xlabel("planned moves k")
            view_axis.xaxis.set_major_locator(MaxNLocator(integer=True))
            view_axis.set_ylabel("turned since first view (512 = 45°)")
            view_axis.set_title("planned views")
            frames.append(
                pd.DataFrame(
                    {
                        "arm": rollout.arm,
                        "track": rollout.track_ids[index],
                        "k": ks,
                        "true_object": label,
                        "true_belief": beliefs[:, label],
                        "position_offset": offsets,
                    }
                )
            )
    png, svg = render(figure)
    caption = (
        f"{study.caption}. The policy of the lowest stored seed, rolled under the evaluation protocol from the first "
        "frame of every test track; shown is the track whose true-object belief rises most (an illustration, not a "
        "statistic), with the three other objects that reach the highest belief."
    )
    if missing:
        caption += f" Not run: {'; '.join(missing)}."
    return FigureOutput(study.name, study, caption, png, svg, pd.concat(frames, ignore_index=True), tuple(missing))


# What the report reads of stored runs ------------------------------------------------------------
def report_curve_metrics() -> tuple[str, ...]:
    """The training-curve columns the report uses: those its figures draw and its claims test."""
    drawn = curve_metrics(list(studies.STUDIES.values()))
    tested = [metric for claim in CLAIMS for metric in claim.curve_metrics]
    return tuple(dict.fromkeys([*drawn, *tested, tables.BUFFER_FILL_METRIC, *studies.WHY_CURVE_METRICS]))


def configuration_entries(stored: StoredResults) -> list[ResolvedEntry]:
    """Every stored (method, variant), labelled by that pair, sorted."""
    configurations = stored.tables.runs[["method", "variant"]].drop_duplicates().sort_values(["method", "variant"])
    return [
        ResolvedEntry(method, variant, f"{method}/{variant}", "", method_cheats(method))
        for method, variant in configurations.itertuples(index=False)
    ]


# The headline figure -------------------------------------------------------------------------------
LEARNED, BLIND, BOUND = "learned planners", "blind baselines", "bounds"
LINE_KIND_STYLES: dict[str, str] = {LEARNED: "-", BLIND: "--", BOUND: ":"}
"""One line style per kind of entry in the headline figure: learned planners solid, blind baselines
(random, sequential moves) dashed, bounds (the first view alone below, the cheating oracle above) dotted."""
BOUND_METHODS = ("single_view",)
"""Baselines that bound the planners rather than compete with them (the oracle, which cheats, is one too)."""
HEADLINE_COLORS: tuple[tuple[float, float, float] | str, ...] = (
    *(color for index, color in enumerate(COLORS) if index != 7),  # the palette's grey is the oracle's
    "#000000",
    "#8b0000",
    "#006400",
    "#00008b",
    "#8b4513",
    "#9400d3",
    "#b8860b",
    "#008b8b",
    "#ff1493",
    "#556b2f",
    "#4682b4",
)
"""Distinct colours, one per line of the headline figure (the cheating oracle keeps CHEAT_COLOR)."""


def line_kind(method: str) -> str:
    """:data:`LEARNED`, :data:`BLIND` or :data:`BOUND` for a method (or baseline) name."""
    if method_cheats(method) or method in BOUND_METHODS:
        return BOUND
    if catalog.is_available(method) and catalog.get_entry(method).baseline:
        return BLIND
    return LEARNED


def line_kinds(study: Study) -> dict[str, str]:
    """The kind of every line of ``study``'s figure, by its legend label."""
    return {entry.label: line_kind(entry.method) for entry in study_entries(study)}


def headline_figure(panels: Sequence[Panel], kinds: dict[str, str]) -> Figure:
    """Accuracy against k, one wide panel per arm: line style by kind (``kinds``: label -> kind, as
    :func:`line_kinds` gives; unknown labels are learned planners), each line its own colour (the same
    entry keeps its colour across panels), a light 95% CI band, and the legend beside the axes, grouped
    by kind under a heading each."""
    labels = list(dict.fromkeys(line.label for panel in panels for line in panel.lines if not line.cheats))
    if len(labels) > len(HEADLINE_COLORS):
        raise ValueError(f"{len(labels)} lines but {len(HEADLINE_COLORS)} distinct colours for the headline figure")
    color_of = dict(zip(labels, HEADLINE_COLORS, strict=False))
    order = list(LINE_KIND_STYLES)
    with matplotlib.rc_context(STYLE):
        figure = Figure(figsize=(9.0, 4.2 * len(panels)), layout="constrained")
        axes = figure.subplots(len(panels), 1, squeeze=False)[:, 0]
        for axis, panel in zip(axes, panels, strict=True):
            handles: dict[str, list[Line2D]] = {kind: [] for kind in order}
            for index, line in enumerate(panel.lines):
                b = line.band
                kind = BOUND if line.cheats else kinds.get(line.label, LEARNED)
                color = CHEAT_COLOR if line.cheats else color_of[line.label]
                (drawn,) = axis.plot(
                    b.x,
                    b.mean,
                    color=color,
                    linestyle=LINE_KIND_STYLES[kind],
                    marker=MARKERS[index % len(MARKERS)],
                    markersize=4,
                    linewidth=1.8,
                    label=f"{line.label} (n={b.n_seeds})",
                )
                handles[kind].append(drawn)
                if b.n_seeds > 1:
                    axis.fill_between(b.x, b.ci_low, b.ci_high, color=color, alpha=0.12, linewidth=0)
            axis.set_title(panel.title)
            axis.set_xlabel("planned moves k (k = 0: the first view alone)")
            axis.set_ylabel("recognition accuracy")
            axis.xaxis.set_major_locator(MaxNLocator(integer=True))
            legend: list[Line2D] = []
            for kind in order:
                if handles[kind]:
                    style = {"-": "solid", "--": "dashed", ":": "dotted"}[LINE_KIND_STYLES[kind]]
                    legend.append(Line2D([], [], linestyle="none", label=f"{kind} ({style})"))
                    legend += handles[kind]
            axis.legend(handles=legend, fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return figure
