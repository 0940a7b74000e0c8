"""Calibration of the why-studies' picks, by simulation through :mod:`benchmarks.reporting.why`'s
own functions: under a global null (every planner as good as random, on validation and on test)
the per-setting pick (best of 4 planners on validation, its test difference at the Bonferroni level
for 4) and the overall pick (best of 40 configurations, level for 40; and with half of them
logging no validation curve, best of the 20 that could be picked, level for 20) must read decisive
("beats" or "trails" random) at most 5% of the time plus 3 Monte Carlo standard errors, at 3, 5 and
10 seeds.
A negative control shows the simulation can fail: the best of 40 picked on the test split and read
at 95% (the old rule) "beats random" far more often."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.reporting import stats, why

DRAWS = 1000
LIMIT = 0.05 + 3 * math.sqrt(0.05 * 0.95 / DRAWS)
SD = 0.03
"""Seed-to-seed std of accuracy at k = T (about the quick runs' on synth); the rates do not depend on it."""


def _rows(rng: np.random.Generator, n_settings: int, n_planners: int, seeds: int) -> list[dict]:
    """Planner rows as :func:`why.planner_rows` makes them, every mean equal (0.7): the global null."""
    rows = []
    for _ in range(n_settings):
        random = rng.normal(0.7, SD, seeds)
        for _ in range(n_planners):
            rows.append(
                {"values": rng.normal(0.7, SD, seeds), "validation": rng.normal(0.7, SD, seeds), "random": random}
            )
    return rows


def decisive(item: dict) -> bool:
    return item["verdict"].startswith(("beats", "trails"))


def rates(seeds: int, draws: int = DRAWS, seed: int = 0, control: bool = False) -> dict[str, float]:
    """Share of draws in which each rule reads decisive under the global null (with ``control``,
    also how often the old rule's best of 40 on test "beats random")."""
    rng = np.random.default_rng(seed)
    counts = {"per setting": 0, "overall": 0, "overall, half without a curve": 0}
    counts.update({"test pick, unadjusted": 0} if control else {})
    for _ in range(draws):
        rows = _rows(rng, n_settings=10, n_planners=4, seeds=seeds)
        counts["per setting"] += decisive(why.setting_pick(rows[:4]))
        counts["overall"] += decisive(why.overall_pick(rows))
        blind = [{**row, "validation": np.zeros(0)} if i % 2 else row for i, row in enumerate(rows)]
        counts["overall, half without a curve"] += decisive(why.overall_pick(blind))
        if control:
            peeked = max(rows, key=lambda row: row["values"].mean())
            verdict = why.judge(peeked["values"], peeked["random"], stats.CONFIDENCE)["verdict"]
            counts["test pick, unadjusted"] += verdict.startswith("beats")
    return {name: count / draws for name, count in counts.items()}


@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_the_picks_are_calibrated_under_a_global_null(seeds):
    measured = rates(seeds, control=seeds == 3)
    assert measured["per setting"] <= LIMIT, measured
    assert measured["overall"] <= LIMIT, measured
    assert measured["overall, half without a curve"] <= LIMIT, measured
    if seeds == 3:  # the negative control: the same simulation flags a pick on the test split
        assert measured["test pick, unadjusted"] > LIMIT, measured


def test_the_pick_reads_validation_never_test():
    """A planner best on test but worst on validation is not picked; ties go to the first."""
    rows = [
        {"values": np.array([0.9, 0.9]), "validation": np.array([0.1, 0.2]), "random": np.array([0.5, 0.6])},
        {"values": np.array([0.1, 0.2]), "validation": np.array([0.8, 0.8]), "random": np.array([0.5, 0.6])},
        {"values": np.array([0.5, 0.5]), "validation": np.zeros(0), "random": np.array([0.5, 0.6])},
    ]
    pick = why.setting_pick(rows)
    assert pick["best"] is rows[1] and pick["candidates"] == 3 and pick["unpickable"] == 1
    assert pick["confidence"] == pytest.approx(1 - 0.05 / 2)  # the two that could be picked
    # 0.15 - 0.55 = -0.4; Welch se sqrt(0.005 / 2 + 0.005 / 2) = 0.070711, df 2, t_{1 - 0.05/4, 2} = 6.2053.
    assert pick["difference"] == pytest.approx(-0.4)
    assert pick["ci_high"] == pytest.approx(-0.4 + 6.2053 * 0.070711, abs=1e-3)
    assert why.setting_pick([rows[2]]) is None  # no validation curve: nothing can be picked
