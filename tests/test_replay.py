"""Replay library: sum-tree, prioritized (TD3-VTM eq. 7, 8, 11), uniform and single-use replay."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from aorbench.replay import Frames, PrioritizedReplay, ReplaySample, SingleUseReplay, SumTree, UniformReplay

SPEC = {"x": ((2,), torch.float32), "tag": ((), torch.int64)}


def rows(tags) -> dict[str, torch.Tensor]:
    """Rows whose ``tag`` identifies them and whose ``x`` repeats the tag."""
    tag = torch.as_tensor(tags, dtype=torch.int64)
    return {"x": tag[:, None].float().repeat(1, 2), "tag": tag}


def assert_consistent(tree: SumTree) -> None:
    """Every internal node is exactly the sum of its two children."""
    internal = np.arange(1, tree.first_leaf)
    np.testing.assert_array_equal(tree.nodes[internal], tree.nodes[2 * internal] + tree.nodes[2 * internal + 1])


# Sum-tree -----------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    capacity=st.integers(1, 70),
    batches=st.lists(
        st.lists(
            st.tuples(st.integers(0, 10_000), st.floats(0.0, 1e6, allow_nan=False, allow_infinity=False)),
            min_size=1,
            max_size=20,
        ),
        min_size=1,
        max_size=8,
    ),
)
def test_total_is_sum_of_leaves_after_any_updates(capacity, batches):
    tree = SumTree(capacity)
    expected = np.zeros(capacity)
    for batch in batches:
        indices = np.array([index % capacity for index, _ in batch])
        values = np.array([value for _, value in batch])
        tree.update(indices, values)
        for index, value in zip(indices, values, strict=True):  # sequential reference: last wins
            expected[index] = value
        np.testing.assert_array_equal(tree.leaves(), expected)
        assert tree.total == pytest.approx(float(np.sum(expected)), rel=1e-12, abs=1e-300)
        assert_consistent(tree)


def test_duplicate_indices_in_one_update_keep_the_last_value():
    tree = SumTree(8)
    tree.update(np.arange(8), np.ones(8))
    tree.update(np.array([3, 5, 3, 3, 5]), np.array([10.0, 20.0, 30.0, 40.0, 50.0]))
    assert tree.leaves()[3] == 40.0 and tree.leaves()[5] == 50.0
    assert tree.total == 6.0 + 40.0 + 50.0
    assert_consistent(tree)


def test_sampling_frequencies_match_priorities():
    generator = torch.Generator().manual_seed(1234)
    priorities = np.random.default_rng(7).gamma(0.5, size=50) + 1e-3  # skewed
    tree = SumTree(64)  # 14 leaves beyond the 50 stay zero and must never be drawn
    tree.update(np.arange(50), priorities)
    draws = 200_000
    counts = np.bincount(np.concatenate([tree.sample(10_000, generator) for _ in range(draws // 10_000)]), minlength=64)
    assert counts[50:].sum() == 0
    expected = draws * priorities / priorities.sum()
    assert stats.chisquare(counts[:50], expected).pvalue > 1e-3
    # The test has power: uniform frequencies are rejected outright.
    assert stats.chisquare(np.full(50, draws / 50), expected).pvalue < 1e-12


def test_sampling_never_returns_zero_leaves_at_the_edges():
    tree = SumTree(1000)
    tree.update(np.array([0, 999]), np.array([1e-300, 1.0]))
    assert set(tree.find_prefix(np.array([0.0, 1e-301, 1.0 - 1e-16, 1.0, 2.0])).tolist()) <= {0, 999}


def test_rejects_bad_updates():
    tree = SumTree(4)
    with pytest.raises(IndexError):
        tree.update(np.array([4]), np.array([1.0]))
    with pytest.raises(ValueError):
        tree.update(np.array([0]), np.array([-1.0]))
    with pytest.raises(ValueError):
        tree.update(np.array([0]), np.array([np.nan]))


# Storage ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("buffer_type", [PrioritizedReplay, UniformReplay])
def test_wrap_around_replaces_the_oldest(buffer_type):
    buffer = buffer_type(5, SPEC)
    buffer.extend(rows([0, 1, 2]))
    indices = buffer.extend(rows([3, 4, 5, 6]))
    assert indices.tolist() == [3, 4, 0, 1]
    assert len(buffer) == 5
    assert sorted(buffer.storage.tensors["tag"].tolist()) == [2, 3, 4, 5, 6]  # 0 and 1 replaced
    sample = buffer.sample(500, torch.Generator().manual_seed(0))
    assert set(sample.data["tag"].tolist()) == {2, 3, 4, 5, 6}
    assert torch.equal(sample.data["x"][:, 0].long(), sample.data["tag"])


# Prioritized replay -------------------------------------------------------------------------------
def test_new_items_get_the_maximal_priority_with_the_exponent_applied_once():
    buffer = PrioritizedReplay(10, SPEC, exponent=0.6, eps=0.01)
    first = buffer.extend(rows([0, 1]))
    np.testing.assert_allclose(buffer.tree.leaves(first.numpy()), 1.0)  # p_1 = 1 before any TD error
    buffer.update_priorities(first, torch.tensor([4.99, -0.5]))  # p = |delta| + eps = 5.0, 0.51
    np.testing.assert_allclose(buffer.tree.leaves(first.numpy()), [5.0**0.6, 0.51**0.6])
    new = buffer.extend(rows([2]))
    leaf = buffer.tree.leaves(new.numpy())[0]
    assert leaf == pytest.approx(5.0**0.6)
    assert leaf != pytest.approx(5.0 ** (0.6 * 0.6))  # TorchRL's old bug: alpha applied twice
    buffer.update_priorities(first, torch.tensor([0.0, 0.0]))  # p_max is a running maximum
    assert buffer.tree.leaves(buffer.extend(rows([3])).numpy())[0] == pytest.approx(5.0**0.6)


def test_priorities_follow_eq_8_and_probabilities_eq_7():
    buffer = PrioritizedReplay(4, SPEC, exponent=0.5, eps=0.01)
    indices = buffer.extend(rows([0, 1, 2, 3]))
    buffer.update_priorities(indices, torch.tensor([0.99, -3.99, 0.0, 8.99]))
    p = np.array([1.0, 4.0, 0.01, 9.0])
    np.testing.assert_allclose(buffer.probabilities(indices).numpy(), p**0.5 / np.sum(p**0.5))


def hand_made_buffer(weighting: str) -> PrioritizedReplay:
    """Capacity 10, three transitions with priorities p = 1, 4, 16 (lambda = 0.5: leaves 1, 2, 4)."""
    buffer = PrioritizedReplay(10, SPEC, exponent=0.5, eps=0.5, weighting=weighting, beta=0.5)
    indices = buffer.extend(rows([0, 1, 2]))
    buffer.update_priorities(indices, torch.tensor([0.5, 3.5, 15.5]))
    return buffer


def sampled_weights(buffer: PrioritizedReplay) -> tuple[dict[int, float], ReplaySample]:
    sample = buffer.sample(300, torch.Generator().manual_seed(0))
    assert set(sample.indices.tolist()) == {0, 1, 2}
    weights = dict(zip(sample.indices.tolist(), sample.weights.tolist(), strict=True))
    return weights, sample


def test_rho_of_eq_11_uses_the_capacity():
    weights, _ = sampled_weights(hand_made_buffer("capacity"))
    # P = (1, 2, 4) / 7 and K = 10: rho = 1 / (K P) = 0.7, 0.35, 0.175.
    assert weights == pytest.approx({0: 0.7, 1: 0.35, 2: 0.175})


def test_rho_with_the_current_size():
    weights, _ = sampled_weights(hand_made_buffer("size"))
    assert weights == pytest.approx({0: 7 / 3, 1: 7 / 6, 2: 7 / 12})


def test_rho_as_schaul_per_weights():
    weights, sample = sampled_weights(hand_made_buffer("per_beta"))
    # w = (n P)^-beta normalised by the batch maximum (transition 0, the least likely, is in it).
    raw = {i: (3 * p / 7) ** -0.5 for i, p in enumerate([1, 2, 4])}
    assert weights == pytest.approx({i: w / raw[0] for i, w in raw.items()})
    assert sample.weights.max().item() == pytest.approx(1.0)


def test_only_updated_indices_change_priority():
    buffer = PrioritizedReplay(6, SPEC)
    buffer.extend(rows(range(6)))
    before = buffer.tree.leaves().copy()
    buffer.update_priorities(torch.tensor([1, 4]), torch.tensor([2.0, 3.0]))
    changed = np.flatnonzero(buffer.tree.leaves() != before)
    assert changed.tolist() == [1, 4]


# Uniform and single-use replay ---------------------------------------------------------------------
def test_uniform_replay_is_uniform_with_unit_weights():
    buffer = UniformReplay(100, SPEC)
    buffer.extend(rows(range(20)))
    sample = buffer.sample(40_000, torch.Generator().manual_seed(3))
    assert torch.equal(sample.weights, torch.ones(40_000))
    counts = np.bincount(sample.data["tag"].numpy(), minlength=20)
    assert counts.size == 20
    assert stats.chisquare(counts).pvalue > 1e-3


def test_single_use_replay_hands_out_each_transition_exactly_once():
    buffer = SingleUseReplay(8, SPEC)
    seen = []
    next_tag = 0
    for added in [3, 5, 2, 6, 1, 7, 4]:
        buffer.extend(rows(range(next_tag, next_tag + added)))
        next_tag += added
        while buffer.ready(4):
            sample = buffer.sample(4)
            assert torch.equal(sample.weights, torch.ones(4))
            seen.extend(sample.data["tag"].tolist())
    assert seen == list(range(len(seen)))  # oldest first, none twice, none skipped
    assert len(buffer) == next_tag - len(seen) < 4


def test_single_use_replay_refuses_to_drop_unused_transitions():
    buffer = SingleUseReplay(4, SPEC)
    buffer.extend(rows([0, 1, 2]))
    with pytest.raises(ValueError):
        buffer.extend(rows([3, 4]))
    with pytest.raises(ValueError):
        buffer.sample(4)


# Frames: 8-bit images stored as uint8 ---------------------------------------------------------------
def frame_rows(n: int, size: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """``n`` flattened (3, size, size) frames as an env presents them: float32 k/255, and a tag."""
    levels = torch.randint(256, (n, 3 * size * size), generator=torch.Generator().manual_seed(seed))
    return {"obs": levels.to(torch.uint8).numpy().astype(np.float32) / np.float32(255.0), "tag": torch.arange(n)}


@pytest.mark.parametrize("buffer_type", [PrioritizedReplay, UniformReplay, SingleUseReplay])
@pytest.mark.parametrize("size", [64, 256])  # the quick and the paper profile's frames
def test_frames_are_stored_as_uint8_and_read_back_bitwise(buffer_type, size):
    capacity = 6
    buffer = buffer_type(capacity, {"obs": Frames((3 * size * size,)), "tag": ((), torch.int64)})
    stored = buffer.storage.tensors["obs"]
    assert stored.dtype == torch.uint8 and stored.shape == (capacity, 3 * size * size)
    # A quarter of float32's bytes: 12 KiB (64x64x3) or 192 KiB (256x256x3) a frame.
    assert stored.numel() * stored.element_size() == capacity * 3 * size * size
    assert buffer.storage.nbytes == capacity * (3 * size * size + 8)
    given = frame_rows(4, size)
    given["obs"] = torch.from_numpy(given["obs"])  # numpy's float32 k/255, as the Reacher computes them
    buffer.extend(given)
    assert torch.equal(stored[:4].long(), torch.round(given["obs"] * 255).long())
    sample = buffer.sample(4, torch.Generator().manual_seed(0))
    assert sample.data["obs"].dtype == torch.float32
    assert torch.equal(sample.data["obs"], given["obs"][sample.data["tag"]])  # bitwise the values stored


def test_frames_take_uint8_and_refuse_values_that_are_not_8_bit():
    buffer = UniformReplay(3, {"obs": Frames((4,))})
    buffer.extend({"obs": torch.tensor([[0, 1, 254, 255]], dtype=torch.uint8)})
    expected = torch.tensor([[0.0, 1.0, 254.0, 255.0]]) / 255.0  # float32 k/255
    assert torch.equal(buffer.storage.read(torch.tensor([0]))["obs"], expected)
    for bad in ([[0.5, 0.0, 0.0, 0.0]], [[1.5, 0.0, 0.0, 0.0]], [[-1 / 255, 0.0, 0.0, 0.0]]):
        with pytest.raises(ValueError, match="k/255"):
            buffer.extend({"obs": torch.tensor(bad)})


def test_sampled_rows_are_the_stored_rows_of_the_sampled_indices():
    """Storage reads with index_select: the same rows as plain indexing, repeats included."""
    buffer = UniformReplay(50, {"obs": ((7,), torch.float32), "action": ((), torch.int64)})
    generator = torch.Generator().manual_seed(0)
    stored = {"obs": torch.rand(40, 7, generator=generator), "action": torch.arange(40)}
    buffer.extend(stored)
    sample = buffer.sample(200, generator)  # 200 draws of 40 rows: repeats
    assert sample.indices.unique().numel() < 200
    for name, rows in stored.items():
        assert torch.equal(sample.data[name], rows[sample.indices])
