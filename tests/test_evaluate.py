"""The evaluator: per-k tables, determinism, and the baseline orderings on synth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aorbench.evaluate import EvalConfig, evaluate
from aorbench.tracks import TrackSet
from baselines import Oracle, RandomContinuous, RandomDiscrete, RandomFullMove, Sequential, SingleView


@pytest.fixture(scope="module")
def test_tracks(small_synth):
    return TrackSet.from_dataset(small_synth, "left", "test")


def test_table_shape_and_k0_is_single_view(test_tracks):
    result = evaluate(RandomContinuous(), test_tracks, EvalConfig(horizon=5))
    table = result.table
    assert table["k"].tolist() == list(range(6))
    assert (table["n_starts"] == test_tracks.n_frames).all()
    single = evaluate(SingleView(), test_tracks, EvalConfig(horizon=5)).table
    assert table["accuracy"][0] == single["accuracy"][0]
    assert single["accuracy"].nunique() == 1 and single["entropy"].nunique() == 1  # frozen belief


def test_k0_accuracy_is_the_classifier_accuracy(small_synth, test_tracks):
    result = evaluate(SingleView(), test_tracks, EvalConfig(horizon=1))
    rows = small_synth.rows("left", "test")
    expected = (small_synth.beliefs[rows].argmax(1) == small_synth.frames["label"].to_numpy()[rows]).mean()
    assert result.table["accuracy"][0] == pytest.approx(expected)


def test_deterministic_and_seeded(test_tracks):
    config = EvalConfig(horizon=4, max_starts=300, seed=3, batch_size=128)
    first, second = evaluate(RandomContinuous(), test_tracks, config), evaluate(RandomContinuous(), test_tracks, config)
    np.testing.assert_array_equal(first.correct, second.correct)
    np.testing.assert_array_equal(first.start_frames, second.start_frames)
    other = evaluate(RandomContinuous(), test_tracks, EvalConfig(horizon=4, max_starts=300, seed=4))
    assert not np.array_equal(first.start_frames, other.start_frames)


def test_batching_does_not_change_results(test_tracks):
    small = evaluate(Sequential(), test_tracks, EvalConfig(horizon=3, batch_size=97))
    large = evaluate(Sequential(), test_tracks, EvalConfig(horizon=3))
    np.testing.assert_array_equal(small.correct, large.correct)


def test_sequential_moves_to_the_next_frame(three_class_tracks):
    from aorbench.env import EnvConfig, ViewpointPlanningVecEnv

    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(), num_envs=2)
    obs = env.reset(start_frames=torch.tensor([0, 5]))
    policy = Sequential()
    positions = []
    for _ in range(4):
        env.step(policy.act(obs, env, torch.Generator()))
        positions.append(env.position.tolist())
    assert positions == [[100, 1300], [200, 1300], [300, 1300], [300, 1300]]


def test_orderings_at_T(test_tracks):
    """single view <= sequential < random < oracle at k = T (the foundation's acceptance check)."""
    config = EvalConfig(horizon=12)
    final = {
        name: evaluate(policy, test_tracks, config).table["accuracy"].iloc[-1]
        for name, policy in {
            "single": SingleView(),
            "sequential": Sequential(),
            "random": RandomContinuous(),
            "random_discrete": RandomDiscrete(),
            "oracle": Oracle(n_candidates=17),
        }.items()
    }
    assert final["single"] <= final["sequential"] < final["random"] < final["oracle"]
    assert final["random_discrete"] < final["oracle"]


def test_random_full_move_moves_the_whole_range_either_way(test_tracks):
    """Every action is action_low or action_high, about half each; the evaluator's moves are the
    same ones (nothing clamped further), and the run is reproducible from its seed."""
    from aorbench.env import EnvConfig, ViewpointPlanningVecEnv

    env = ViewpointPlanningVecEnv(test_tracks, EnvConfig(), num_envs=4000, seed=0)
    actions = RandomFullMove().act(env.reset(), env, torch.Generator().manual_seed(0))
    assert set(actions.tolist()) == {env.action_low, env.action_high}
    assert abs((actions > 0).double().mean().item() - 0.5) < 0.03
    assert torch.equal(env.moves_of(actions), actions)
    config = EvalConfig(horizon=6, max_starts=200, seed=3)
    first, second = (evaluate(RandomFullMove(), test_tracks, config) for _ in range(2))
    np.testing.assert_array_equal(first.correct, second.correct)


def test_observer_sees_every_step_and_given_starts(test_tracks):
    starts = torch.tensor([0, 5, 17, 40])
    seen: dict[int, list[np.ndarray]] = {}

    def observe(k, env, rows):
        seen.setdefault(k, []).append(env.log_belief.argmax(-1) == env.label)

    config = EvalConfig(horizon=3, batch_size=3)
    result = evaluate(RandomContinuous(), test_tracks, config, starts=starts, observer=observe)
    np.testing.assert_array_equal(result.start_frames, starts.numpy())
    assert sorted(seen) == [0, 1, 2, 3] and all(len(batches) == 2 for batches in seen.values())  # 2 batches
    for k, batches in seen.items():
        np.testing.assert_array_equal(torch.cat(batches).numpy(), result.correct[:, k])
    # Observing changes nothing.
    plain = evaluate(RandomContinuous(), test_tracks, config, starts=starts)
    np.testing.assert_array_equal(plain.correct, result.correct)


def test_repeats_average_fresh_draws_from_the_same_starts(test_tracks):
    protocol = EvalConfig(max_starts=300, seed=3)
    once = evaluate(RandomContinuous(), test_tracks, protocol)
    twenty = evaluate(RandomContinuous(), test_tracks, EvalConfig(max_starts=300, seed=3, repeats=20))
    n = once.correct.shape[0]
    assert twenty.correct.shape == (20 * n, 13) and twenty.table["n_starts"].iloc[0] == 20 * n
    assert np.array_equal(twenty.start_frames, np.tile(once.start_frames, 20))  # the same starts each pass
    # Each pass draws afresh from one generator, and the table is the mean over all of them.
    passes = twenty.correct.reshape(20, n, 13)
    assert not np.array_equal(passes[0], passes[1])
    assert np.allclose(twenty.table["accuracy"], passes.mean(axis=(0, 1)))
    # A deterministic policy gives the same numbers with any number of repeats.
    sequential = [evaluate(Sequential(), test_tracks, EvalConfig(max_starts=300, repeats=r)).table for r in (1, 3)]
    assert np.allclose(sequential[0]["accuracy"], sequential[1]["accuracy"])
    with pytest.raises(ValueError, match="repeats"):
        EvalConfig(repeats=0)


def test_the_random_baselines_are_evaluated_with_20_repeats():
    from benchmarks.definitions import catalog
    from benchmarks.definitions.profiles import get_profile
    from benchmarks.running.grid import DatasetRef, resolve_run

    data, paper = DatasetRef("synth", "ab" * 32), get_profile("paper")

    def protocol(method: str, overrides: dict | None = None) -> dict:
        entry = catalog.get_entry(method)
        return resolve_run(entry, entry.default_variant, paper, "left", 0, data, {}, overrides).eval_config

    assert protocol("random")["repeats"] == protocol("random_discrete")["repeats"] == 20
    assert protocol("sequential")["repeats"] == protocol("td3_vtm")["repeats"] == 1
    assert protocol("random", {"repeats": 2})["repeats"] == 2  # --set eval.repeats goes on top
