"""Replay buffers: a vectorised sum-tree, prioritized replay, uniform replay and single-use replay.

Shared library pieces for the off-policy methods (TD3-VTM and its variants, DDPG, DQL):

- :class:`SumTree`: an array-backed binary tree over float64 whose leaves are priorities and whose
  every internal node is the sum of its two children (Schaul et al. 2016, appendix B.2.1; TD3-VTM
  sec. 4.2.2). Batched ``update`` and batched ``sample`` by prefix-sum descent: the only Python
  loop runs over the ~log2(K) tree levels, never over samples.
- :class:`PrioritizedReplay`: TD3-VTM's viewpoint transition buffer (sec. 3.4): capacity K,
  FIFO replacement once full, sampling by eq. 7, priorities by eq. 8, new transitions at the
  maximal priority, and the importance-sampling weight rho of eq. 11 (or a named alternative).
- :class:`UniformReplay`: the uniform strategy of Lin (1992) (TD3-VTM sec. 4.3.3), rho = 1.
- :class:`SingleUseReplay`: no reuse (TD3-VTM's woVTM ablation): every stored transition is
  handed out in exactly one minibatch, oldest first, and then discarded.

Every buffer stores named tensors in preallocated torch buffers (``torch.empty``: pages are only
touched as the buffer fills, so a capacity of 1e6 costs memory only for what is stored), takes
batches of rows with ``extend`` and returns a :class:`ReplaySample`. Every random draw comes from
the caller's ``torch.Generator``. A field declared :class:`Frames` holds rendered 8-bit images:
given as float32 k/255 (what an env's pixel observation is), stored as uint8 (a quarter of the
memory: a 256x256x3 frame is 192 KiB, not 768 KiB), read back as the same float32 values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch

Weighting = Literal["capacity", "size", "per_beta", "none"]
"""How :class:`PrioritizedReplay` computes the importance-sampling weight rho_i.

- ``"capacity"``: rho_i = 1 / (K P(i)), TD3-VTM eq. 11 as written, with the capacity K even
  while the buffer is not yet full (the paper's form; the default).
- ``"size"``: rho_i = 1 / (n P(i)) with n the number of stored transitions, so that the weights
  average to 1 under P from the first transition on.
- ``"per_beta"``: Schaul et al. (2016) sec. 3.4: w_i = (n P(i))^-beta, divided by the largest
  w in the minibatch (the per-batch normalisation of common PER implementations);
- ``"none"``: rho_i = 1 (prioritized sampling without correction, TD3-VTM's woBC).
"""


class SumTree:
    """A sum-tree over ``capacity`` float64 leaves, updated and sampled in batches.

    Layout: ``nodes[1]`` is the root, node ``j`` has children ``2j`` and ``2j + 1``, and leaf ``i``
    is node ``i + 2**depth``. Leaves beyond ``capacity`` stay zero and are never sampled.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"sum-tree capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.depth = max(1, math.ceil(math.log2(capacity)))
        self.first_leaf = 1 << self.depth
        self.nodes = np.zeros(2 * self.first_leaf, dtype=np.float64)

    @property
    def total(self) -> float:
        """The sum of all leaves (the root)."""
        return float(self.nodes[1])

    def leaves(self, indices: np.ndarray | None = None) -> np.ndarray:
        """Leaf values at ``indices`` (all ``capacity`` leaves when None), as a float64 array."""
        if indices is None:
            return self.nodes[self.first_leaf : self.first_leaf + self.capacity]
        return self.nodes[self.first_leaf + np.asarray(indices, dtype=np.int64)]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``indices`` to ``values``; where an index repeats, its last value wins.

        Parents are recomputed as the sum of their two children (not patched with deltas), level
        by level, so repeated indices and repeated parents leave a consistent tree.
        """
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if indices.shape != values.shape:
            raise ValueError(f"{indices.shape[0]} indices but {values.shape[0]} values")
        if indices.size == 0:
            return
        if indices.min() < 0 or indices.max() >= self.capacity:
            raise IndexError(f"sum-tree leaf index out of range [0, {self.capacity})")
        if not np.all(values >= 0) or not np.all(np.isfinite(values)):
            raise ValueError("sum-tree priorities must be finite and non-negative")
        # Last occurrence of each index: the first occurrence in the reversed arrays.
        unique, first_in_reversed = np.unique(indices[::-1], return_index=True)
        nodes = self.nodes
        node = unique + self.first_leaf
        nodes[node] = values[::-1][first_in_reversed]
        for _ in range(self.depth):
            node = node >> 1
            left = node << 1
            nodes[node] = nodes[left] + nodes[left | 1]

    def find_prefix(self, targets: np.ndarray) -> np.ndarray:
        """Leaf indices i with sum(leaves[:i]) <= target < sum(leaves[:i + 1]), for each target.

        The descent only enters subtrees with a positive sum, so a zero-priority leaf is never
        returned even where float rounding puts a target at the edge of the total.
        """
        targets = np.asarray(targets, dtype=np.float64).copy()
        nodes = self.nodes
        node = np.ones(targets.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * node
            left_sum = nodes[left]
            go_right = (targets >= left_sum) & (nodes[left + 1] > 0)
            targets -= left_sum * go_right
            node = left + go_right
        return node - self.first_leaf

    def sample(self, n: int, generator: torch.Generator) -> np.ndarray:
        """``n`` i.i.d. leaf indices drawn with probability leaf_i / total (TD3-VTM eq. 7)."""
        total = self.total
        if not total > 0:
            raise ValueError("cannot sample from a sum-tree whose leaves are all zero")
        uniforms = torch.rand(n, dtype=torch.float64, generator=generator).numpy()
        return self.find_prefix(uniforms * total)


@dataclass(frozen=True)
class ReplaySample:
    """One minibatch: storage ``indices`` (int64), the stored ``data`` rows, and the
    importance-sampling ``weights`` rho (float32, shape (n,); all ones where no correction)."""

    indices: torch.Tensor
    data: dict[str, torch.Tensor]
    weights: torch.Tensor


@dataclass(frozen=True)
class Frames:
    """A stored field of 8-bit frames: rows given as float32 values k/255 (k = 0..255, the pixel
    observation of a rendered RGB image) or as uint8 k, kept as uint8 and read back as float32
    k/255, bitwise the values given. A float that is not some k/255 is refused (it would be
    rounded: a silent change of the observation)."""

    shape: tuple[int, ...]
    """Per-row shape, e.g. (3 * 64 * 64,) for flattened (3, 64, 64) frames."""

    @staticmethod
    def encode(value: torch.Tensor) -> torch.Tensor:
        if value.dtype == torch.uint8:
            return value
        levels = torch.round(value * 255.0)
        in_range = bool(((levels >= 0) & (levels <= 255)).all())
        if not in_range or not torch.equal(levels / 255.0, value):
            raise ValueError("Frames fields take 8-bit images as values k/255 (k = 0..255) or uint8")
        return levels.to(torch.uint8)

    @staticmethod
    def decode(stored: torch.Tensor) -> torch.Tensor:
        return stored.to(torch.float32) / 255.0


TensorSpec = Mapping[str, tuple[tuple[int, ...], torch.dtype] | Frames]
"""Field name -> (per-row shape, dtype) of the tensors a buffer stores, or :class:`Frames`."""


class _Storage:
    """Preallocated ring storage of named tensors: FIFO replacement once ``capacity`` is reached."""

    def __init__(self, capacity: int, spec: TensorSpec, device: torch.device | str = "cpu") -> None:
        if capacity < 1:
            raise ValueError(f"replay capacity must be positive, got {capacity}")
        if not spec:
            raise ValueError("a replay buffer needs at least one stored field")
        self.capacity = capacity
        self.frames = {name for name, field in spec.items() if isinstance(field, Frames)}
        self.tensors = {
            name: torch.empty((capacity, *field.shape), dtype=torch.uint8, device=device)
            if isinstance(field, Frames)
            else torch.empty((capacity, *field[0]), dtype=field[1], device=device)
            for name, field in spec.items()
        }
        self.cursor = 0  # next row to write
        self.size = 0

    def write(self, rows: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Write a batch of rows at the cursor, overwriting the oldest; returns their indices."""
        if set(rows) != set(self.tensors):
            raise KeyError(f"expected fields {sorted(self.tensors)}, got {sorted(rows)}")
        n = {int(value.shape[0]) for value in rows.values()}
        if len(n) != 1:
            raise ValueError(f"fields disagree on the number of rows: {sorted(n)}")
        (n,) = n
        if n > self.capacity:
            raise ValueError(f"cannot add {n} rows to a buffer of capacity {self.capacity}")
        indices = (self.cursor + torch.arange(n)) % self.capacity
        for name, value in rows.items():
            stored = Frames.encode(value) if name in self.frames else value
            self.tensors[name][indices] = stored.to(self.tensors[name].dtype)
        self.cursor = (self.cursor + n) % self.capacity
        self.size = min(self.size + n, self.capacity)
        return indices

    def read(self, indices: torch.Tensor) -> dict[str, torch.Tensor]:
        """The rows at ``indices``; :class:`Frames` fields converted to float32 here, per sample."""
        # index_select, not tensor[indices]: the same rows, 2-3x faster for a row gather on the CPU.
        rows = {name: tensor.index_select(0, indices) for name, tensor in self.tensors.items()}
        return {name: Frames.decode(row) if name in self.frames else row for name, row in rows.items()}

    @property
    def nbytes(self) -> int:
        """Bytes the storage takes once full."""
        return sum(tensor.numel() * tensor.element_size() for tensor in self.tensors.values())


class _Replay:
    """What every replay buffer shares: its :class:`_Storage`, ``len`` (rows stored), ``capacity``,
    and :meth:`extend`, which stores a batch of rows and returns their indices."""

    storage: _Storage

    def __len__(self) -> int:
        return self.storage.size

    @property
    def capacity(self) -> int:
        return self.storage.capacity

    def extend(self, rows: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.storage.write(rows)


class PrioritizedReplay(_Replay):
    """Proportional prioritized replay: TD3-VTM sec. 3.4 (eq. 7, 8, 11), after Schaul et al. 2016.

    - sampling: P(i) = p_i^lambda / sum_l p_l^lambda (eq. 7), i.i.d. from a :class:`SumTree`
      whose leaves hold p_i^lambda;
    - priorities: p_i = |delta_i| + eps (eq. 8), set by :meth:`update_priorities` only for the
      sampled transitions (sec. 3.4);
    - new transitions enter with the maximal priority p_max seen so far (Schaul et al. 2016,
      Algorithm 1 line 6: p_t = max_{i<t} p_i; p_1 = 1), stored as p_max^lambda with the
      exponent applied once;
    - weights: rho per ``weighting`` (see :data:`Weighting`; eq. 11 by default).
    """

    def __init__(
        self,
        capacity: int,
        spec: TensorSpec,
        *,
        exponent: float = 0.6,
        eps: float = 0.01,
        weighting: Weighting = "capacity",
        beta: float = 0.4,
        device: torch.device | str = "cpu",
    ) -> None:
        if exponent < 0:
            raise ValueError(f"priority exponent must be non-negative, got {exponent}")
        if eps <= 0:
            raise ValueError(f"priority eps must be positive, got {eps}")
        if weighting not in ("capacity", "size", "per_beta", "none"):
            raise ValueError(f"unknown weighting {weighting!r}")
        self.storage = _Storage(capacity, spec, device)
        self.tree = SumTree(capacity)
        self.exponent = exponent
        self.eps = eps
        self.weighting = weighting
        self.beta = beta
        self.max_priority = 1.0  # p_max, before the exponent

    def extend(self, rows: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Store a batch of transitions with the maximal priority; returns their indices."""
        indices = super().extend(rows)
        leaf = self.max_priority**self.exponent
        self.tree.update(indices.numpy(), np.full(indices.shape[0], leaf))
        return indices

    def probabilities(self, indices: torch.Tensor) -> torch.Tensor:
        """P(i) of eq. 7 for the given indices, float64."""
        leaves = torch.from_numpy(self.tree.leaves(indices.numpy()))
        return leaves / self.tree.total

    def sample(self, n: int, generator: torch.Generator) -> ReplaySample:
        """``n`` transitions drawn i.i.d. by eq. 7, with their weights rho."""
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        indices = torch.from_numpy(self.tree.sample(n, generator))
        probabilities = self.probabilities(indices)
        if self.weighting == "capacity":
            weights = 1.0 / (self.capacity * probabilities)  # eq. 11
        elif self.weighting == "size":
            weights = 1.0 / (len(self) * probabilities)
        elif self.weighting == "per_beta":  # Schaul et al. 2016, sec. 3.4
            weights = (len(self) * probabilities) ** -self.beta
            weights = weights / weights.max()
        else:
            weights = torch.ones_like(probabilities)
        return ReplaySample(indices, self.storage.read(indices), weights.to(torch.float32))

    def update_priorities(self, indices: torch.Tensor, td_error: torch.Tensor) -> None:
        """Set p_i = |delta_i| + eps (eq. 8) for the sampled ``indices``; the leaf is p_i^lambda."""
        priorities = td_error.detach().abs().to(torch.float64).cpu().numpy() + self.eps
        self.max_priority = max(self.max_priority, float(priorities.max()))
        self.tree.update(indices.numpy(), priorities**self.exponent)


class UniformReplay(_Replay):
    """Uniform experience replay (Lin 1992): every stored transition equally likely, rho = 1."""

    def __init__(self, capacity: int, spec: TensorSpec, *, device: torch.device | str = "cpu") -> None:
        self.storage = _Storage(capacity, spec, device)

    def sample(self, n: int, generator: torch.Generator) -> ReplaySample:
        if len(self) == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        indices = torch.randint(len(self), (n,), generator=generator)
        return ReplaySample(indices, self.storage.read(indices), torch.ones(n))


class SingleUseReplay(_Replay):
    """No reuse: each stored transition is handed out in exactly one minibatch, then discarded.

    A FIFO queue of capacity ``capacity``: :meth:`sample` returns the ``n`` oldest unused
    transitions and removes them; :meth:`ready` says whether ``n`` are waiting. Adding to a full
    queue is an error (it would drop transitions unused), so the caller must consume as it adds.
    """

    def __init__(self, capacity: int, spec: TensorSpec, *, device: torch.device | str = "cpu") -> None:
        self.storage = _Storage(capacity, spec, device)
        self.head = 0  # oldest unused row

    def ready(self, n: int) -> bool:
        return len(self) >= n

    def extend(self, rows: Mapping[str, torch.Tensor]) -> torch.Tensor:
        n = int(next(iter(rows.values())).shape[0])
        if len(self) + n > self.capacity:
            raise ValueError(
                f"single-use buffer of capacity {self.capacity} holds {len(self)} unused rows: "
                f"adding {n} would discard unused transitions"
            )
        return super().extend(rows)

    def sample(self, n: int, generator: torch.Generator | None = None) -> ReplaySample:
        """The ``n`` oldest unused transitions, removed from the buffer (``generator`` unused)."""
        if n > len(self):
            raise ValueError(f"single-use buffer holds {len(self)} unused rows, {n} requested")
        indices = (self.head + torch.arange(n)) % self.capacity
        data = self.storage.read(indices)
        self.head = (self.head + n) % self.capacity
        self.storage.size -= n
        return ReplaySample(indices, data, torch.ones(n))
