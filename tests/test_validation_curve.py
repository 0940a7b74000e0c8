"""The validation curve during training: method-agnostic, on the validation split, training unchanged."""

from __future__ import annotations

import pandas as pd
import pytest

from aorbench.env import EnvConfig
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import Policy, load_policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from benchmarks.definitions.profiles import get_profile
from benchmarks.running.executors import execute_run
from benchmarks.running.grid import DatasetRef, resolve_run

#: Runs of a few seconds: TD3-VTM logs every 50 transitions, PPO-DE every iteration, E-TRPO every
#: pass, DQL every 50 iterations. The paper reference merges runs with and without a validation
#: curve as one run, so every why-planner is checked. The last step listed is always the final
#: policy's score (PPO-DE and DQL: validate_every does not reach it, the final validation does).
SMALL = {
    "td3_vtm": ({"total_steps": 150, "learning_starts": 64, "log_every": 50, "hidden_sizes": [16]}, 50, [50, 100, 150]),
    "ppo_de": ({"iterations": 3, "num_trajectories": 16, "hidden_size": 32, "minibatch_size": 64}, 2, [2, 3]),
    "etrpo": ({"passes": 3, "sequences_per_pass": 8}, 1, [1, 2, 3]),
    "dql": (
        {"iterations": 150, "log_every": 50, "learning_starts": 64, "num_envs": 16, "batch_size": 32},
        100,
        [100, 150],
    ),
}


def test_checkpoint_merges_scores_into_the_row_of_its_step_and_skips_until_due():
    record = TrainingRecord()
    built = []

    def make_policy() -> str:
        built.append(1)
        return "policy"

    record.checkpoint(10, make_policy)  # no validator: nothing is built
    record.set_validation(lambda policy: {"val_accuracy": 0.5}, every=20)
    for step in (10, 20, 30, 45):
        record.log(step, loss=1.0)
        record.checkpoint(step, make_policy)
    record.checkpoint(60, make_policy)  # no row of step 60 yet: a row of its own
    frame = record.frame()
    assert len(built) == 3
    assert frame["step"].tolist() == [10, 20, 30, 45, 60]
    assert frame["val_accuracy"].isna().tolist() == [True, False, True, False, False]
    with pytest.raises(ValueError):
        record.set_validation(lambda policy: {}, every=0)


def test_the_final_validation_fills_the_last_row_once():
    scored = []

    def validator(policy: str) -> dict[str, float]:
        scored.append(policy)
        return {"val_accuracy": 0.7, "val_mean_accuracy": 0.6}

    record = TrainingRecord()
    record.log(10, loss=1.0)
    record.log(20, loss=0.5)
    record.validate_final(validator, "final")
    assert record.frame()["val_accuracy"].isna().tolist() == [True, False] and scored == ["final"]
    record.validate_final(validator, "again")  # the last row holds scores already: not scored twice
    assert scored == ["final"] and record.validation_seconds > 0
    empty = TrainingRecord()  # a method that logged nothing: a row of its own at step 0
    empty.validate_final(validator, "final")
    assert empty.frame().to_dict("records") == [{"step": 0, "val_accuracy": 0.7, "val_mean_accuracy": 0.6}]


@pytest.mark.parametrize("method", sorted(SMALL))
def test_validation_curve_is_on_the_validation_split_and_leaves_training_unchanged(method, small_synth, tmp_path):
    entry = catalog.get_entry(method)
    overrides, every, steps = SMALL[method]
    ref = DatasetRef("synth", small_synth.hash)
    smoke = get_profile("smoke")
    plain = resolve_run(entry, entry.default_variant, smoke, "left", 0, ref, overrides)
    validated = resolve_run(entry, entry.default_variant, smoke, "left", 0, ref, overrides, {"validate_every": every})
    without = execute_run(plain, ref, {}, small_synth)
    result = execute_run(validated, ref, {}, small_synth)

    # Training and the test evaluation are the same with or without the validation curve.
    assert result.policy == without.policy
    pd.testing.assert_frame_equal(result.evaluation, without.evaluation)
    # Without a curve a learned run still scores its final policy on validation, once, in its last row:
    # the same number the curve ends with.
    final = without.curves.dropna(subset=["val_accuracy"])
    assert final["step"].tolist() == [without.curves["step"].iloc[-1]] == [steps[-1]]
    curve = result.curves.dropna(subset=["val_accuracy"])
    assert final["val_accuracy"].iloc[-1] == curve["val_accuracy"].iloc[-1]
    assert curve["step"].tolist() == steps
    assert curve["val_accuracy"].between(0, 1).all() and curve["val_mean_accuracy"].between(0, 1).all()
    assert result.provenance["wall_time_s"]["validation"] > 0
    # CPU time is kept apart the same way: the validation's is not counted as training.
    assert 0 < result.provenance["cpu_time_s"]["validation"] <= result.provenance["wall_time_s"]["validation"] * 1.5
    assert result.provenance["cpu_time_s"]["train"] > 0

    # The last point is the final policy on the validation tracks, not the test tracks.
    (tmp_path / "policy.pt").write_bytes(result.policy)
    policy: Policy = load_policy(tmp_path / "policy.pt")
    val = TrackSet.from_dataset(small_synth, "left", "val", belief_floor=EnvConfig().belief_floor)
    protocol = EvalConfig(**{**validated.eval_config})
    expected = evaluate(policy, val, protocol).table["accuracy"].iloc[-1]
    if method == "td3_vtm":  # deterministic policy: the same number
        assert curve["val_accuracy"].iloc[-1] == pytest.approx(expected)
    test_tracks = TrackSet.from_dataset(small_synth, "left", "test")
    assert set(val.track_id).isdisjoint(test_tracks.track_id)
