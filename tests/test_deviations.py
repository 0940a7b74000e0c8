"""The report's deviations table shows each method's *default variant*, not its config class's defaults."""

from __future__ import annotations

from benchmarks.definitions import catalog
from benchmarks.reporting.tables import deviations_table
from methods import dql


def _chosen(method: str) -> dict[str, str]:
    frame = deviations_table([catalog.get_entry(method)]).display
    rows = frame[frame.method == method]
    return dict(zip(rows.field, rows.chosen, strict=True))


def test_dql_rows_are_the_original_variant_not_the_class_defaults():
    entry = catalog.get_entry("dql")
    assert entry.default_variant == "original"
    chosen = _chosen("dql")
    assert dql.Config().update != "online"  # the class's defaults are the hybrid's
    assert chosen["update"] == "online" and chosen["td_blend"] == "annealed" and chosen["init"] == "original"


def test_a_method_of_the_config_is_no_field():
    # DQL's Config has an epsilon() schedule method beside its INTERPRETATIONS key "epsilon".
    assert callable(dql.Config().epsilon)
    assert _chosen("dql")["epsilon"] == "—"
