"""Calibration of every decision rule of the report, by simulation through its own functions.

    python -m benchmarks.reporting.calibration [--draws N]

prints, per rule and number of seeds per configuration (3, 5, 10), the rate at which the rule
reads decisive under its null (the wrong reading it guards against, at the least favourable point
of that null) and its power at effects of +0.03 and +0.06 accuracy, with seeds drawn from normal
distributions of the pooled seed-to-seed std of the stored runs
(:data:`~benchmarks.reporting.claims.ACCURACY_SEED_STD`, 0.033). ``tests/test_calibration.py``
runs the same simulations and fails if any error rate exceeds 5% plus three Monte Carlo standard
errors.

Every rule goes through the function the report uses: :func:`~benchmarks.reporting.stats.welch`
for the contrasts, :func:`~benchmarks.reporting.stats.family_decisions` for a claim's comparisons
(as :mod:`benchmarks.reporting.claims` judges them) and
:func:`~benchmarks.reporting.stats.change_decisions` for ``python -m benchmarks.compare`` and the
summary's "k of N planners beat random". The effect columns are distances from the rule's null
boundary, in accuracy:

- single comparison (A > B, alone in its claim): null A = B, error = P(holds or fails); power
  = P(holds) at A - B = effect;
- all-must-hold claim (three planners each > one baseline, sharing it): null "some comparison is
  not positive", at its least favourable point (one planner equal to the baseline, two far above),
  error = P(claim holds); power = P(claim holds) with every planner at +effect;
- any-fails claim (the same claim): null "no comparison is negative", at all planners equal to
  the baseline, error = P(claim fails); power = P(claim fails) with one planner at -effect;
- non-inferiority (A >= B, margin 0.03): null at the boundary A - B = -0.03, error = P(holds or
  fails); power = P(holds) at A - B = -0.03 + effect (+0.03: A = B);
- equivalence (TOST, margin 0.03): null at the boundary |A - B| = 0.03, error = the larger of
  P(holds) and P(fails) there; power = P(holds) at |A - B| = 0.03 - effect (only +0.03, A = B,
  lies inside the margin: NaN for +0.06);
- compare (10 configurations, Holm across them): null "nothing changed", error = P(any reads
  changed); power = P(the one configuration shifted by +effect reads "B higher");
- beats random (7 planners against random, Holm across them): null "no planner differs from
  random", error = P(any reads beats random); power = P(the one planner at +effect does).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from aorbench.errors import AorError, cli_entry
from benchmarks.reporting import claims, stats
from benchmarks.reporting.claims import ACCURACY_SEED_STD, NON_INFERIORITY_MARGIN
from benchmarks.reporting.stats import Direction

SEED_COUNTS = (3, 5, 10)
"""Seeds per configuration simulated."""
EFFECTS = (0.03, 0.06)
"""Effects (distance from the null boundary, accuracy) at which power is measured."""
DRAWS = 20_000
"""Simulated experiments per cell (Monte Carlo standard error at a 5% rate: 0.0015)."""
SEED = 20261221
SIGMA = ACCURACY_SEED_STD
"""Seed-to-seed std of every simulated configuration."""
MARGIN = NON_INFERIORITY_MARGIN
"""The margin of the non-inferiority and equivalence rules simulated (the claims' declared one)."""
PLANNERS_IN_CLAIM = 3
CONFIGURATIONS_COMPARED = 10
PLANNERS_AGAINST_RANDOM = 7
FAR = 1.0
"""A difference no draw can miss (30 stds): the other comparisons of the least favourable null."""


def _welch_family(
    rng: np.random.Generator, centres: Sequence[float], weights: np.ndarray, seeds: int, draws: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal seeds of each configuration (mean ``centres[g]``, std :data:`SIGMA`), and the Welch
    (value, se, df) of each row of ``weights`` (comparisons x configurations): (draws, comparisons)."""
    centres = np.asarray(centres, dtype=np.float64)
    x = centres[None, :, None] + SIGMA * rng.standard_normal((draws, centres.size, seeds))
    means, variances = x.mean(axis=2), x.var(axis=2, ddof=1)
    counts = np.full(means.shape, seeds)
    parts = [stats.welch(means, variances, counts, row) for row in np.atleast_2d(weights)]
    return tuple(np.stack([part[i] for part in parts], axis=-1) for i in range(3))  # type: ignore[return-value]


def _pair(effect: float) -> tuple[list[float], np.ndarray]:
    return [effect, 0.0], np.array([[1.0, -1.0]])


def _planners(effects: Sequence[float]) -> tuple[list[float], np.ndarray]:
    """Planners at ``effects`` above one shared baseline (the last configuration): planner_i - baseline."""
    m = len(effects)
    weights = np.hstack([np.eye(m), -np.ones((m, 1))])
    return [*effects, 0.0], weights


def _claim(rng: np.random.Generator, effects: Sequence[float], seeds: int, draws: int) -> np.ndarray:
    centres, weights = _planners(effects)
    value, se, df = _welch_family(rng, centres, weights, seeds, draws)
    return stats.family_decisions([Direction.GREATER] * len(effects), value, se, df)[2]


def _single(rng: np.random.Generator, direction: Direction, difference: float, seeds: int, draws: int) -> np.ndarray:
    centres, weights = _pair(difference)
    value, se, df = _welch_family(rng, centres, weights, seeds, draws)
    margin = [MARGIN] if direction in (Direction.AT_LEAST, Direction.EQUIVALENT) else None
    return stats.family_decisions([direction], value, se, df, margin)[0][:, 0]


def _changes(rng: np.random.Generator, shifts: Sequence[float], seeds: int, draws: int) -> np.ndarray:
    """compare's rule: per configuration, B (shifted) against A, Welch on both, Holm across."""
    k = len(shifts)
    centres = [0.0] * k + list(shifts)
    weights = np.hstack([-np.eye(k), np.eye(k)])  # B_i - A_i
    value, se, df = _welch_family(rng, centres, weights, seeds, draws)
    return stats.change_decisions(value, se, df)[0]


def _beats(rng: np.random.Generator, effects: Sequence[float], seeds: int, draws: int) -> np.ndarray:
    """The summary's count: planners against one random baseline, Holm across the planners."""
    centres, weights = _planners(effects)
    value, se, df = _welch_family(rng, centres, weights, seeds, draws)
    return stats.change_decisions(value, se, df)[0]


@dataclass(frozen=True)
class Rule:
    name: str
    null: str
    error: Callable[[np.random.Generator, int, int], float]
    """(rng, seeds, draws) -> the rate of the wrong decisive reading under the null."""
    power: Callable[[np.random.Generator, float, int, int], float]
    """(rng, effect, seeds, draws) -> the rate of the right decisive reading at that effect."""


def _equivalence_power(rng: np.random.Generator, effect: float, seeds: int, draws: int) -> float:
    """P(equivalent) at a true difference ``effect`` inside the nearer end of the margin; NaN beyond
    the margin (the largest distance from both ends is the margin itself, at A = B)."""
    if effect > MARGIN + 1e-12:
        return math.nan
    return float((_single(rng, Direction.EQUIVALENT, MARGIN - effect, seeds, draws) == 1).mean())


def _equivalence_error(rng: np.random.Generator, seeds: int, draws: int) -> float:
    codes = _single(rng, Direction.EQUIVALENT, MARGIN, seeds, draws)
    return float(max((codes == 1).mean(), (codes == -1).mean()))


m, k, p = PLANNERS_IN_CLAIM, CONFIGURATIONS_COMPARED, PLANNERS_AGAINST_RANDOM
RULES: tuple[Rule, ...] = (
    Rule(
        "single comparison (A > B)",
        "A = B: P(holds or fails)",
        lambda rng, n, d: float((_single(rng, Direction.GREATER, 0.0, n, d) != 0).mean()),
        lambda rng, e, n, d: float((_single(rng, Direction.GREATER, e, n, d) == 1).mean()),
    ),
    Rule(
        f"all-must-hold claim ({m} comparisons)",
        "one planner = baseline, the others far above: P(claim holds)",
        lambda rng, n, d: float((_claim(rng, [0.0] + [FAR] * (m - 1), n, d) == 1).mean()),
        lambda rng, e, n, d: float((_claim(rng, [e] * m, n, d) == 1).mean()),
    ),
    Rule(
        f"any-fails claim ({m} comparisons)",
        "every planner = baseline: P(claim fails)",
        lambda rng, n, d: float((_claim(rng, [0.0] * m, n, d) == -1).mean()),
        lambda rng, e, n, d: float((_claim(rng, [-e] + [0.0] * (m - 1), n, d) == -1).mean()),
    ),
    Rule(
        f"non-inferiority (A >= B, margin {MARGIN:g})",
        f"A - B = -{MARGIN:g}: P(holds or fails)",
        lambda rng, n, d: float((_single(rng, Direction.AT_LEAST, -MARGIN, n, d) != 0).mean()),
        lambda rng, e, n, d: float((_single(rng, Direction.AT_LEAST, -MARGIN + e, n, d) == 1).mean()),
    ),
    Rule(
        f"equivalence (TOST 90%, margin {MARGIN:g})",
        f"|A - B| = {MARGIN:g}: the larger of P(holds), P(fails)",
        _equivalence_error,
        _equivalence_power,
    ),
    Rule(
        f"compare ({k} configurations, Holm)",
        "nothing changed: P(any configuration reads changed)",
        lambda rng, n, d: float((_changes(rng, [0.0] * k, n, d) != 0).any(axis=-1).mean()),
        lambda rng, e, n, d: float((_changes(rng, [e] + [0.0] * (k - 1), n, d)[:, 0] == 1).mean()),
    ),
    Rule(
        f"beats random ({p} planners, Holm)",
        "every planner = random: P(any planner reads beats random)",
        lambda rng, n, d: float((_beats(rng, [0.0] * p, n, d) == 1).any(axis=-1).mean()),
        lambda rng, e, n, d: float((_beats(rng, [e] + [0.0] * (p - 1), n, d)[:, 0] == 1).mean()),
    ),
)
"""Every decision rule the report applies (see the module docstring for each null and power)."""


@dataclass(frozen=True)
class Cell:
    rule: str
    null: str
    seeds: int
    error: float
    power: tuple[float, ...]
    """Power at each of :data:`EFFECTS`."""


def monte_carlo_limit(draws: int, alpha: float = stats.ALPHA) -> float:
    """The largest error rate consistent with a true rate of ``alpha``: alpha + 3 Monte Carlo std errors."""
    return alpha + 3.0 * math.sqrt(alpha * (1.0 - alpha) / draws)


def calibrate(
    draws: int = DRAWS, seed_counts: Sequence[int] = SEED_COUNTS, effects: Sequence[float] = EFFECTS, seed: int = SEED
) -> list[Cell]:
    """Every rule's error rate and power at every number of seeds (one generator: reproducible)."""
    rng = np.random.default_rng(seed)
    return [
        Cell(
            rule.name,
            rule.null,
            n,
            rule.error(rng, n, draws),
            tuple(rule.power(rng, effect, n, draws) for effect in effects),
        )
        for rule in RULES
        for n in seed_counts
    ]


def _rate(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.3f}"


def table(cells: Sequence[Cell], effects: Sequence[float] = EFFECTS) -> str:
    """The cells as a Markdown table."""
    header = [
        "rule",
        "null simulated (error = wrong decisive reading)",
        "seeds",
        "error",
        *(f"power +{e:g}" for e in effects),
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for cell in cells:
        lines.append(
            f"| {cell.rule} | {cell.null} | {cell.seeds} | {_rate(cell.error)} | "
            + " | ".join(_rate(value) for value in cell.power)
            + " |"
        )
    return "\n".join(lines) + "\n"


def _plan_cell(value: object) -> str:
    if isinstance(value, float):
        return str(int(value)) if math.isfinite(value) else "—"
    return "—" if value is None else str(value)


def seed_plan_text() -> str:
    """:func:`~benchmarks.reporting.claims.seed_plan` as Markdown, with what it assumes."""
    plan = claims.seed_plan()
    columns = list(plan.columns)
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for row in plan.itertuples(index=False):
        cells = [_plan_cell(value) for value in row]
        lines.append("| " + " | ".join(cells) + " |")
    return (
        f"Seeds per configuration for 80% power, every configuration with the pooled seed-to-seed std "
        f"{claims.ACCURACY_SEED_STD:g} of mean accuracy (conservative against the 20-repeat random baseline, "
        "whose std is near 0), Welch's test at 0.05. holds: every comparison must hold (intersection-union), "
        "each at power 0.8^(1/m); fails: Holm over the m comparisons (0.05/m); one comparison: the hardest "
        "alone. —: not an accuracy claim.\n\n" + "\n".join(lines) + "\n"
    )


@cli_entry
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.reporting.calibration", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--draws", type=int, default=DRAWS, help=f"simulated experiments per cell (default {DRAWS})")
    parser.add_argument(
        "--seed-plan",
        action="store_true",
        help="instead: the seeds per configuration each paper claim needs for the declared effects (before any run)",
    )
    args = parser.parse_args(argv)
    if args.seed_plan:
        sys.stdout.write(seed_plan_text())
        return 0
    if args.draws < 100:
        raise AorError(f"--draws must be at least 100 (got {args.draws}): fewer cannot estimate a 5% rate")
    cells = calibrate(args.draws)
    sys.stdout.write(
        f"Seeds normal with std {SIGMA:g} (pooled over the stored runs); {args.draws} draws per cell; error limit "
        f"{monte_carlo_limit(args.draws):.4f} (5% + 3 Monte Carlo std errors).\n\n{table(cells)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
