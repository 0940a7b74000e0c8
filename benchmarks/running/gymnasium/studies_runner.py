"""The runner of the Gymnasium studies that ``python -m benchmarks.replicate`` runs after the papers'
grid: the thesis study on Reacher (:mod:`benchmarks.running.gymnasium.thesis_runner`) and the
validation against Stable-Baselines3 (:mod:`benchmarks.running.gymnasium.validation_runner`, the
profile's cases
:data:`~benchmarks.definitions.gymnasium.validation_definition.REPLICATE_CASES`, both sides, seeds
0-9, 50 evaluation episodes per seed), at the grid's profile.

Both store one JSON file per finished run and skip it when it exists, so an interrupted replicate
resumes them too. :func:`plan` lists every run with whether it is done and its estimated seconds:
the measured seconds per environment step of stored runs of the same cell or case (any profile;
a pixel cell timed at another frame size is scaled by the ratio of the frames' pixel counts, since
rendering and the CNN grow with them), and no estimate for a cell or case never run on this machine.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from aorbench.errors import AorError
from benchmarks.definitions.gymnasium import validation_definition
from benchmarks.definitions.gymnasium.thesis_definition import PROFILES as THESIS_PROFILES
from benchmarks.definitions.gymnasium.thesis_definition import Cell, all_cells, budget
from benchmarks.running.gymnasium.validation_runner import ValidationOptions, default_workers

THESIS_STUDY = "thesis-reacher"
VALIDATION_STUDY = "validation"
THESIS_SUBFOLDER = "thesis"
VALIDATION_SUBFOLDER = "validation"
VALIDATION_SEEDS = tuple(range(validation_definition.DEFAULT_SEEDS))
"""The validation's ten seeds (its command's default)."""
VALIDATION_SIDES = ("ours", "sb3")
VALIDATION_EVAL_EPISODES = validation_definition.DEFAULT_EVAL_EPISODES
REPLICATE_LEAVES_OUT: dict[str, tuple[str, ...]] = {"paper": ("pixels",)}
"""Thesis observations a full replicate leaves out per profile: at the paper profile a pixel cell
(1e5 steps of 256x256 frames) takes days on a CPU core (DQN ~6, DDPG ~40, measured per update), and
the methods do not use a GPU; ``python -m benchmarks.ablation thesis-reacher --profile paper`` runs
them on their own."""


@dataclass(frozen=True)
class GymRun:
    """One run of a Gymnasium study."""

    study: str
    name: str
    """The thesis cell, or the validation case and side ("pendulum-td3/ours")."""
    seed: int
    path: Path
    """Where its finished run is stored (it exists once done)."""
    steps: int
    seconds: float | None
    """Estimated wall seconds; None: no stored run to time it from."""

    @property
    def done(self) -> bool:
        return self.path.exists()


@dataclass(frozen=True)
class GymPlan:
    profile: str
    runs: tuple[GymRun, ...]

    @property
    def to_do(self) -> list[GymRun]:
        return [run for run in self.runs if not run.done]

    def studies(self) -> list[str]:
        return list(dict.fromkeys(run.study for run in self.runs))

    def lines(self) -> list[str]:
        """Per study: runs done and to do, and the estimated seconds of those to do (both studies
        train one run per core at once, smoke one: :func:`default_workers`)."""
        out, workers = [], default_workers(self.profile)
        for study in self.studies():
            runs = [run for run in self.runs if run.study == study]
            pending = [run for run in runs if not run.done]
            known = [run.seconds for run in pending if run.seconds is not None]
            untimed = len(pending) - len(known)
            cost = f"est. {sum(known):.0f} s of runs" + (f" + {untimed} run(s) never timed here" if untimed else "")
            at_once = f"about {sum(known) / workers:.0f} s on {workers} worker(s)"
            out.append(f"{study}: {len(runs) - len(pending)} done, {len(pending)} to do ({cost}; {at_once})")
        return out

    @property
    def estimated_s(self) -> float:
        return sum(run.seconds or 0.0 for run in self.to_do)


def _rows(folder: Path, pattern: str) -> list[dict]:
    return [json.loads(path.read_text()) for path in sorted(folder.glob(pattern))] if folder.is_dir() else []


def _seconds_per_step(rows: list[dict], profile: str, frame_size: int | None) -> float | None:
    """Mean seconds per step of ``rows``, preferring those of ``profile``; a pixel run timed at
    another frame size is scaled to ``frame_size`` by the pixel counts."""
    if not rows:
        return None
    same = [row for row in rows if row.get("profile", profile) == profile]
    chosen = same or rows
    rates = []
    for row in chosen:
        rate = row["wall_s"] / max(row["steps"], 1)
        stored_frame = row.get("frame_size")
        if frame_size and stored_frame:
            rate *= (frame_size / stored_frame) ** 2
        rates.append(rate)
    return sum(rates) / len(rates)


def replicate_cells(profile: str) -> list[Cell]:
    """The thesis cells a full replicate runs at ``profile`` (:data:`REPLICATE_LEAVES_OUT`)."""
    left_out = REPLICATE_LEAVES_OUT.get(profile, ())
    return [cell for cell in all_cells() if cell.runnable and cell.observation not in left_out]


def thesis_runs(profile: str, results: Path) -> list[GymRun]:
    spec = THESIS_PROFILES[profile]
    root = results / THESIS_SUBFOLDER
    out = []
    for cell in replicate_cells(profile):
        if spec.cells is not None and cell.name not in spec.cells:
            continue
        stored = []
        for folder in sorted(root.glob("*")) if root.is_dir() else []:
            stored += [{**row, "profile": folder.name} for row in _rows(folder, f"{cell.name}-seed*.json")]
        frame = spec.frame_size if cell.observation == "pixels" else None
        rate = _seconds_per_step(stored, profile, frame)
        steps = budget(cell, spec)
        for seed in spec.seeds:
            path = root / profile / f"{cell.name}-seed{seed}.json"
            out.append(GymRun(THESIS_STUDY, cell.name, seed, path, steps, None if rate is None else rate * steps))
    return out


def validation_runs(profile: str, results: Path) -> list[GymRun]:
    root = results / VALIDATION_SUBFOLDER
    out = []
    for name in validation_definition.REPLICATE_CASES[profile]:
        case = validation_definition.CASES[name]
        steps = case.budgets[profile]
        for side in VALIDATION_SIDES:
            rate = _seconds_per_step(_rows(root, f"{name}-{side}-*-seed*.json"), profile, None)
            for seed in VALIDATION_SEEDS:
                path = root / f"{name}-{side}-{profile}-seed{seed}.json"
                seconds = None if rate is None else rate * steps
                out.append(GymRun(VALIDATION_STUDY, f"{name}/{side}", seed, path, steps, seconds))
    return out


def plan(profile: str, results: Path) -> GymPlan:
    """Every run of both studies at ``profile`` under the results folder ``results``."""
    if profile not in THESIS_PROFILES or profile not in validation_definition.PROFILES:
        raise AorError(f"the Gymnasium studies have no profile {profile!r} (choose from {', '.join(THESIS_PROFILES)})")
    return GymPlan(profile, tuple(thesis_runs(profile, results) + validation_runs(profile, results)))


def run(
    gym_plan: GymPlan,
    results: Path,
    report_dir: Path,
    thesis_study: Callable[..., int],
    validation_study: Callable[[ValidationOptions], int],
) -> int:
    """Run what is left of both studies; 0 if all succeeded. A study that cannot start (a missing
    package) is reported in one line and counted. ``thesis_study(profile, out, report_dir, only=...)``
    and ``validation_study(options)`` train a study and write its report or summary
    (:func:`benchmarks.jobs.gymnasium.run_thesis_study` and
    :func:`benchmarks.jobs.gymnasium.run_validation`, passed in: the running wing never imports the
    reporting one): the thesis's report goes into ``report_dir/thesis``."""
    status = 0
    for study in gym_plan.studies():
        try:
            if study == THESIS_STUDY:
                left_out = REPLICATE_LEAVES_OUT.get(gym_plan.profile, ())
                if left_out:
                    what = ", ".join(left_out)
                    print(f"thesis-reacher: {what} cells left out at {gym_plan.profile} (days per run on a CPU)")
                only = ",".join(cell.name for cell in replicate_cells(gym_plan.profile))
                code = thesis_study(
                    gym_plan.profile, results / THESIS_SUBFOLDER, report_dir / THESIS_SUBFOLDER, only=only
                )
            else:
                code = validation_study(
                    ValidationOptions(
                        profile=gym_plan.profile,
                        cases=validation_definition.REPLICATE_CASES[gym_plan.profile],
                        seeds=VALIDATION_SEEDS,
                        sides=VALIDATION_SIDES,
                        eval_episodes=VALIDATION_EVAL_EPISODES,
                        out=results / VALIDATION_SUBFOLDER,
                    )
                )
        except (AorError, ImportError) as error:
            print(f"{study}: not run ({error})", flush=True)
            code = 1
        status = status or code
    return status


def duration(seconds: float) -> str:
    minutes = math.ceil(seconds / 60)
    return f"{minutes // 60} h {minutes % 60:02d} min" if minutes >= 60 else f"{minutes} min"
