"""The protocol, state and budget studies: settings as variants, shared runs, and a smoke of each."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from aorbench.errors import ConfigError
from benchmarks import ablation, replicate
from benchmarks.definitions import catalog
from benchmarks.definitions.profiles import get_profile
from benchmarks.definitions.settings import SETTINGS, join_variant, split_variant
from benchmarks.definitions.studies import WHY_STUDIES, get_study, resolve
from benchmarks.reporting import why
from benchmarks.reporting.claims import CLAIMS
from benchmarks.running.grid import DatasetRef, resolve_run
from benchmarks.store import results
from benchmarks.store.results import ResultTables
from tests.conftest import SMALL_SYNTH

# Its module fixtures are costly: under pytest-xdist (--dist loadgroup) its tests share one worker.
pytestmark = pytest.mark.xdist_group("test_why_studies")


DATA = DatasetRef("synth", "0" * 64)


def spec(method: str, variant: str, profile: str = "quick"):
    return resolve_run(catalog.get_entry(method), variant, get_profile(profile), "left", 0, DATA, {})


def test_variant_names_carry_the_setting():
    assert split_variant("ours@first-frame") == ("ours", SETTINGS["first-frame"])
    assert split_variant("ours") == ("ours", SETTINGS[""])
    assert join_variant("ours", SETTINGS[""]) == "ours"
    with pytest.raises(ConfigError, match="unknown setting"):
        split_variant("ours@sideways")
    with pytest.raises(ConfigError, match="no variant"):
        catalog.get_entry("td3_vtm").check_variant("theirs@first-frame")


@pytest.mark.parametrize(
    ("method", "variant", "canonical"),
    [
        ("td3_vtm", "ours@train-T12", "ours"),  # TD3-VTM trains on T = 12 already
        ("ppo_de", "full@train-T12", "full"),
        ("etrpo", "e-trpo@train-T12", "e-trpo@train-T12"),  # E-TRPO trains on 10
        ("dql", "original@train-T12", "original@train-T12"),  # DQL on 5
        ("random", "default@position", "default"),  # a baseline reads no observation
        ("oracle", "default@history", "default"),
        ("random", "default@position-no-revisit", "default@no-revisit"),
        ("random", "default@budget-10", "default"),  # and trains nothing
        ("random", "default@train-T12", "default"),
        ("random", "default@first-frame", "default@first-frame"),
        ("td3_vtm", "ours@budget-10", "ours@budget-10"),
    ],
)
def test_a_setting_that_changes_nothing_reads_the_common_run(method, variant, canonical):
    assert catalog.get_entry(method).canonical_variant(variant) == canonical


def test_settings_reach_the_training_environment_the_method_and_the_evaluation():
    common = spec("etrpo", "e-trpo")
    horizon = spec("etrpo", "e-trpo@train-T12")
    assert (common.method_config["horizon"], horizon.method_config["horizon"]) == (10, 12)
    assert horizon.training_env["env"]["horizon"] == 12 and horizon.eval_config["horizon"] == 12
    position = spec("td3_vtm", "ours@position")
    assert position.training_env["env"]["state"] == "belief+position"
    assert position.eval_config["state"] == "belief+position"
    assert position.env_overrides == {"state": "belief+position"}
    assert common.training_env["env"]["state"] == "belief" and common.env_overrides == {}
    first = spec("random", "default@first-frame")
    assert first.eval_config["starts"] == "first_frame" and first.training_env is None
    assert spec("random", "default").eval_config["starts"] == "every_frame"
    wrap = spec("dql", "original@wrap")
    assert wrap.method_config["boundary"] == "wrap" and wrap.training_env["env"]["boundary"] == "wrap"
    assert wrap.eval_config["boundary"] == "wrap"
    revisit = spec("oracle", "default@no-revisit")
    assert revisit.eval_config["revisits"] == "no_evidence"
    assert spec("td3_vtm", "ours@position").key.folder_name != spec("td3_vtm", "ours").key.folder_name


def test_budget_fractions_scale_the_profiles_budget_and_the_warm_up():
    # TD3-VTM quick: 1,000 transitions, 300 of warm-up; paper: 20,000 and 1,000.
    assert spec("td3_vtm", "ours@budget-10").method_config["total_steps"] == 100
    assert spec("td3_vtm", "ours@budget-10").method_config["learning_starts"] == 30
    assert spec("td3_vtm", "ours@budget-30", "paper").method_config["total_steps"] == 6_000
    assert spec("td3_vtm", "ours@budget-30", "paper").method_config["learning_starts"] == 300
    assert spec("ppo_de", "full@budget-30").method_config["iterations"] == 18  # of quick's 60
    etrpo = spec("etrpo", "e-trpo@budget-10")
    assert (etrpo.method_config["passes"], etrpo.method_config["sequences_per_pass"]) == (2, 100)
    assert spec("dql", "original@budget-10").method_config["iterations"] == 150
    assert spec("dql", "original@budget-10").work == pytest.approx(spec("dql", "original").work / 10)


def test_the_studies_are_listed_and_share_runs():
    listing = ablation.study_listing()
    for name in WHY_STUDIES:
        assert name in listing
    protocol = resolve(get_study("protocol"))
    pairs = {(entry.method, entry.variant) for entry in protocol}
    # 4 planners and 9 baselines (3 blind, 2 label-free ceilings, the oracle, 3 the claims name) under
    # 6 settings; TD3-VTM's and PPO-DE's train-T12 runs are their common ones, and so are the
    # baselines' (they train nothing); a baseline's first-frame-train run is its first-frame run.
    assert len(protocol) == 78 and len(pairs) == 78 - 2 - 9 - 9
    groups = {entry.group for entry in protocol}
    assert len(groups) == 6


@pytest.fixture(scope="module")
def smoke_results(tmp_path_factory, small_synth):
    """The three studies on the smoke profile in one grid (shared runs trained once), as CI runs them."""
    folder = tmp_path_factory.mktemp("why")
    data = [item for key, value in SMALL_SYNTH.items() for item in ("--set", f"data.{key}={value}")]
    argv = ["--only", *WHY_STUDIES, "--profile", "smoke", "--dataset", "synth", *data]
    argv += ["--set", "eval.validate_every=1"]  # validation curves: the why-studies pick on them
    argv += ["--results", str(folder / "results"), "--report-dir", str(folder / "report"), "--workers", "2"]
    assert replicate.main(argv) == 0
    return folder


def test_smoke_of_each_study(smoke_results):
    runs = results.load_runs(smoke_results / "results" / "runs")
    stored = set(zip(runs["method"], runs["variant"], strict=True))
    for name in WHY_STUDIES:
        expected = {(entry.method, entry.variant) for entry in resolve(get_study(name))}
        assert expected <= stored, name
    assert (runs.groupby(["method", "variant"]).size() == 13).all()  # k = 0..12, one seed, one arm
    first = runs[(runs["method"] == "random") & (runs["variant"] == "default@first-frame")]
    assert first["n_starts"].max() == 24 * 2 * 20  # the first frame of each test track (24 objects x 2), 20 repeats
    assert (smoke_results / "report").is_dir()


# The report's section ---------------------------------------------------------------------------------
def _runs(
    rows: dict[tuple[str, str], list[float]], horizon: int = 2, validation: dict | None = None
) -> ResultTables:
    """Runs whose accuracy is the given per-seed value at every k = 0..horizon, and validation
    curves (``val_accuracy`` at one step) of the runs ``validation`` names."""
    records = [
        {"method": method, "variant": variant, "arm": "left", "seed": seed, "k": k, "accuracy": value, "entropy": 1.0}
        for (method, variant), values in rows.items()
        for seed, value in enumerate(values)
        for k in range(horizon + 1)
    ]
    curves = {
        (method, variant, "left"): {
            seed: pd.DataFrame({"val_accuracy": [value]}, index=pd.Index([10], name="step"))
            for seed, value in enumerate(values)
        }
        for (method, variant), values in (validation or {}).items()
    }
    return ResultTables(pd.DataFrame(records), curves)


HAND = {
    ("td3_vtm", "ours"): [0.58, 0.6, 0.62],
    ("ppo_de", "full"): [0.55, 0.55, 0.55],
    ("etrpo", "e-trpo"): [0.4, 0.4, 0.4],
    ("dql", "original"): [0.45, 0.45, 0.45],
    ("random", "default"): [0.7, 0.7, 0.7],
    ("oracle", "default"): [0.9, 0.9, 0.9],
    ("best_blind", "default"): [0.75, 0.75, 0.75],
    ("every_frame", "default"): [0.8, 0.8, 0.8],
    ("even_sweep", "default"): [0.85, 0.85, 0.85],
    ("td3_vtm", "ours@first-frame"): [0.8, 0.8, 0.8],
    ("ppo_de", "full@first-frame"): [0.5, 0.5, 0.5],
    ("etrpo", "e-trpo@first-frame"): [0.5, 0.5, 0.5],
    ("dql", "original@first-frame"): [0.5, 0.5, 0.5],
    ("random", "default@first-frame"): [0.6, 0.6, 0.6],
    ("random_full_move", "default"): [0.64, 0.66, 0.68],
    ("oracle", "default@first-frame"): [1.0, 1.0, 1.0],
    ("every_frame", "default@first-frame"): [0.9, 0.9, 0.9],
    ("even_sweep", "default@first-frame"): [0.7, 0.7, 0.7],
}
#: Validation scores: TD3-VTM best under both settings; E-TRPO first-frame best on TEST among the
#: rest but not on validation; DQL's common run has no validation curve (it cannot be picked).
HAND_VALIDATION = {
    ("td3_vtm", "ours"): [0.7, 0.7, 0.7],
    ("ppo_de", "full"): [0.6, 0.6, 0.6],
    ("etrpo", "e-trpo"): [0.5, 0.5, 0.5],
    ("td3_vtm", "ours@first-frame"): [0.9, 0.9, 0.9],
    ("ppo_de", "full@first-frame"): [0.6, 0.6, 0.6],
    ("etrpo", "e-trpo@first-frame"): [0.4, 0.4, 0.4],
    ("dql", "original@first-frame"): [0.4, 0.4, 0.4],
}


def hand_tables() -> ResultTables:
    tables = _runs(HAND, validation=HAND_VALIDATION)
    # The best blind policy's record: member rows, the chosen one flagged (constant +160, val 0.74).
    record = pd.DataFrame(
        {"member": [128.0, 160.0, 2001.0], "chosen": [0.0, 1.0, 0.0], "val_accuracy": [0.7, 0.74, 0.6]},
        index=pd.Index([0, 1, 2], name="step"),
    )
    tables.curves[("best_blind", "default", "left")] = {seed: record for seed in range(3)}
    return tables


def test_best_planner_per_setting_and_overall_by_hand():
    tables = hand_tables()
    _, per_setting = why.best_per_setting(tables)
    by_setting = {item["setting"]: item for item in per_setting}
    common = by_setting["common protocol"]
    assert common["best learned"] == "TD3-VTM" and common["accuracy"] == pytest.approx(0.6)
    assert common["validation"] == pytest.approx(0.7) and common["candidates"] == 4
    # Bonferroni over the 3 planners with a validation curve (DQL has none here: never picked).
    assert common["confidence"] == pytest.approx(1 - 0.05 / 3)
    # The gap closed runs to the better label-free ceiling (the even sweep, 0.85), not the oracle (0.9).
    assert common["ceiling_label"] == "Even sweep (label-free ceiling)" and common["ceiling"] == pytest.approx(0.85)
    assert common["difference"] == pytest.approx(-0.1) and common["gap_closed"] == pytest.approx(-0.1 / 0.15)
    assert common["best_blind"] == pytest.approx(0.75) and common["best_blind_difference"] == pytest.approx(-0.15)
    assert common["best_blind_members"] == "constant +160 (3/3 seeds)"
    assert common["best_blind_validation"] == pytest.approx(0.74)
    first = by_setting["first frame of each track"]
    assert first["best learned"] == "TD3-VTM" and first["difference"] == pytest.approx(0.2)
    assert first["ceiling_label"] == "Every frame (label-free ceiling)"
    assert first["gap_closed"] == pytest.approx(0.2 / 0.3)  # (0.8 - 0.6) / (0.9 - 0.6)
    assert first["best_blind_verdict"] == "not run"  # no best_blind@first-frame run stored
    assert first["verdict"] == "inconclusive (one seed)" or first["ci_low"] > 0  # no spread: a point CI
    # train-T12 reads TD3-VTM's and PPO-DE's common runs: they are listed, but counted once overall.
    t12 = by_setting["trained on T = 12"]
    assert t12["best learned"] == "TD3-VTM" and t12["candidates"] == 2
    _, overall = why.best_overall(tables)
    (best,) = overall
    assert (best["best learned"], best["setting"]) == ("TD3-VTM", "first frame of each track")
    assert best["candidates"] == 8  # 4 planners x 2 settings with runs of their own
    assert best["confidence"] == pytest.approx(1 - 0.05 / 7)  # less common DQL, which has no curve
    assert best["verdict"] == "beats random"
    # Random full moves were run under the common protocol only: first-frame's pick has no rival there.
    assert best["full_move_verdict"] == "not run" and math.isnan(best["full_move_difference"])
    assert common["full_move"] == pytest.approx(0.66) and common["full_move_difference"] == pytest.approx(-0.06)
    # Welch: standard error sqrt(2 * 0.0004 / 3) = 0.016330 with 4 degrees of freedom, at the
    # Bonferroni level for 3: t_{1 - 0.05 / 6, 4} = 3.960786.
    assert common["full_move_ci_high"] == pytest.approx(-0.06 + 3.960786 * 0.016330, abs=1e-5)
    assert common["full_move_verdict"] == "inconclusive"


def test_the_pick_is_made_on_validation_not_on_test():
    """Under first-frame, PPO-DE, E-TRPO and DQL tie on test (0.5); without TD3-VTM the pick is the
    best on validation, PPO-DE (0.6), and a planner with no validation curve is never picked."""
    rows = {key: value for key, value in HAND.items() if key[0] != "td3_vtm"}
    tables = _runs(rows, validation=HAND_VALIDATION)
    by_setting = {item["setting"]: item for item in why.best_per_setting(tables)[1]}
    assert by_setting["first frame of each track"]["best learned"] == "PPO-DE"
    assert by_setting["common protocol"]["best learned"] == "PPO-DE"  # DQL (0.45 on test) has no curve
    assert why.best_per_setting(_runs(HAND))[1] == []  # no validation curve at all: no pick


def test_a_planner_without_a_validation_curve_is_counted_and_named_not_picked():
    """Under the common protocol DQL has test runs but no validation curve: the pick is made among
    the other three, the Bonferroni level counts those three (DQL could never be picked), and the table and the sentence
    say that one of the four could not be picked (so the pick does not read as "best of 4")."""
    table, per_setting = why.best_per_setting(hand_tables())
    common = next(item for item in per_setting if item["setting"] == "common protocol")
    first = next(item for item in per_setting if item["setting"] == "first frame of each track")
    assert (common["candidates"], common["unpickable"]) == (4, 1)
    assert common["confidence"] == pytest.approx(1 - 0.05 / 3)
    assert first["confidence"] == pytest.approx(1 - 0.05 / 4)
    assert first["unpickable"] == 0  # every first-frame planner logged a validation curve
    column = "best learned planner (picked on validation)"
    labels = dict(zip(table.display["setting"], table.display[column], strict=True))
    assert labels["common protocol"] == "TD3-VTM (of 4; 1 without a validation curve, never picked)"
    assert labels["first frame of each track"] == "TD3-VTM (of 4)"
    assert "(of 4; 1 without a validation curve, never picked) is TD3-VTM" in why._pick_sentence(common, "the pick")


def test_the_claims_matrix_reads_each_claim_under_each_setting():
    claim = next(claim for claim in CLAIMS if claim.id == "td3-fig5-ours")  # TD3-VTM > TRPO
    moved = why.claim_under(claim, SETTINGS["first-frame"])
    assert {group.resolved().variant for group in moved.groups} == {"ours@first-frame", "e-trpo@first-frame"}
    tables = hand_tables()
    matrix = why.claims_matrix(tables)
    row = matrix.display.set_index("claim").loc["td3-fig5-ours"]
    assert row["first frame of each track"] == "holds"  # 0.8 against 0.5 on every seed
    assert row["common protocol"] == "holds"  # 0.58, 0.6, 0.62 against 0.4: Welch t = 17 with 2 df, decisive after Holm
    assert row["wrap at track ends"] == "not run"


def test_the_report_has_the_why_section(smoke_results, tmp_path):
    from benchmarks import report

    assert report.main(["--results", str(smoke_results / "results"), "--out", str(tmp_path / "report")]) == 0
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Why blind moves win: protocol, state and budget" in text
    for name in ("why_best_planner", "why_best_per_setting", "why_claims_matrix"):
        assert (tmp_path / "report" / "tables" / f"{name}.csv").exists()
    for name in WHY_STUDIES:
        assert (tmp_path / "report" / "figures" / f"why_{name}.png").read_bytes().startswith(b"\x89PNG")
    matrix = pd.read_csv(tmp_path / "report" / "tables" / "why_claims_matrix.csv")
    assert {"td3-fig5-ours", "ppo-fig9"} <= set(matrix["claim"])
    assert set(matrix["setting"]) == {setting or "common" for setting in SETTINGS}
    protocol = pd.read_csv(tmp_path / "report" / "tables" / "protocol.csv").set_index("field")
    assert protocol.loc["starts", "smoke"] == "every_frame"  # the common protocol, not a setting's


def test_no_why_section_without_its_runs():
    tables = _runs({key: value for key, value in HAND.items() if "@" not in key[1]})
    assert why.why_document(tables) is None


def test_best_planner_against_random_uses_the_welch_interval_of_the_verdicts():
    """TD3-VTM 0.58, 0.6, 0.62 against random's 0.7 on 3 seeds: difference -0.1, standard error
    0.02 / sqrt(3) = 0.011547 with 2 degrees of freedom (random has no spread), at the Bonferroni
    level for the 3 planners the pick could choose (DQL has no validation curve):
    t_{1 - 0.05 / 6, 2} = (2p - 1) / sqrt(2p(1 - p)) = 7.648804 (p = 0.991667), so the interval is
    -0.1 -+ 0.088321: it trails random even after the adjustment."""
    tables = hand_tables()
    _, per_setting = why.best_per_setting(tables)
    common = next(item for item in per_setting if item["setting"] == "common protocol")
    assert common["ci_low"] == pytest.approx(-0.188321, abs=1e-5)
    assert common["ci_high"] == pytest.approx(-0.011679, abs=1e-5)
    assert common["verdict"] == "trails random"
    one_seed = _runs(
        {("td3_vtm", "ours"): [0.9], ("random", "default"): [0.7, 0.7]}, validation={("td3_vtm", "ours"): [0.5]}
    )
    alone = next(item for item in why.best_per_setting(one_seed)[1] if item["setting"] == "common protocol")
    assert alone["verdict"] == "inconclusive (one seed)" and math.isnan(alone["ci_low"])
