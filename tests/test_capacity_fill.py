"""TD3-VTM's capacity study (fig. 8): the report's buffer-fill table per K."""

from __future__ import annotations

import pandas as pd

from benchmarks.definitions.studies import STUDIES, resolve
from benchmarks.reporting.tables import buffer_fill_table


def fill_curve(total: int, capacity: int, every: int) -> pd.DataFrame:
    steps = list(range(every, total + 1, every))
    return pd.DataFrame({"buffer_fill": [min(step, capacity) / capacity for step in steps]}, index=steps)


def curves_for(total: int) -> dict:
    """One seed per configuration of the capacity study, ``total`` transitions, logged every 1e4."""
    curves = {}
    for entry in resolve(STUDIES["capacity"]):
        if entry.variant == "woVTM":  # its single-use buffer logs no fill
            curves[(entry.method, entry.variant, "left")] = {0: pd.DataFrame({"td_error": [1.0]}, index=[10_000])}
            continue
        capacity = {"K1e4": 10_000, "K1e5": 100_000, "K1e6": 1_000_000}[entry.variant.split("-")[-1]]
        curves[(entry.method, entry.variant, "left")] = {0: fill_curve(total, capacity, 10_000)}
    return curves


def test_the_table_gives_each_k_its_fill_and_says_when_the_largest_never_fills():
    entries = resolve(STUDIES["capacity"])
    table, note = buffer_fill_table(curves_for(100_000), entries, ["left"])  # the quick profile's 1e5
    rows = table.display.set_index("variant")
    assert "woVTM" not in rows.index
    assert rows.loc["ours-K1e4", "fill at the end (mean)"] == "1.000"
    assert rows.loc["ours-K1e4", "full by (first logged transition)"] == "10,000"
    assert rows.loc["woBC-K1e5", "full by (first logged transition)"] == "100,000"
    assert rows.loc["maxnorm-K1e6", "fill at the end (min)"] == "0.100"
    assert rows.loc["ours-K1e6", "full by (first logged transition)"] == "never (some runs)"
    assert "did not fill" in note and "K = 1e6" in note and "degenerate" in note

    table, note = buffer_fill_table(curves_for(2_000_000), entries, ["left"])  # the paper profile's 2e6
    rows = table.display.set_index("variant")
    assert rows.loc["ours-K1e6", "fill at the end (mean)"] == "1.000"
    assert rows.loc["woBC-K1e6", "full by (first logged transition)"] == "1,000,000"
    assert note.startswith("Every run of the largest buffer (K = 1e6) filled")


def test_no_logged_fill_gives_no_table():
    assert buffer_fill_table({}, resolve(STUDIES["capacity"]), ["left"]) is None
