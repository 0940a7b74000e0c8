"""The one interface every method and baseline acts through, and policy save/load.

A policy maps a batch of states to moves: ``act(obs, env, generator)``. Learned policies use only
``obs`` (and the env's declared spaces); AOR-specific baselines (sequential, oracle) may read the
env's episode state, which is why the env is passed. Randomness comes only from ``generator``, so
an evaluation is reproducible from its seed.

Saved policies are a ``torch.save`` dict ``{"kind", "config", "tensors"}`` loaded with
``weights_only=True``; ``kind`` is looked up in :data:`POLICY_TYPES`, never imported from a string.
"""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from aorbench.errors import AorError

POLICY_TYPES: dict[str, type[Policy]] = {}


def register_policy(kind: str):
    """Class decorator: make a policy type loadable by :func:`load_policy` under ``kind``."""

    def decorate(cls: type[Policy]) -> type[Policy]:
        if kind in POLICY_TYPES and POLICY_TYPES[kind] is not cls:
            raise ValueError(f"policy kind {kind!r} registered twice")
        cls.kind = kind
        POLICY_TYPES[kind] = cls
        return cls

    return decorate


class Policy(abc.ABC):
    """Maps (B, M) beliefs to (B,) moves: float joint units, or long indices for discrete."""

    kind: ClassVar[str] = ""
    action_kind: ClassVar[str] = "continuous"
    #: Shown beside the policy's name everywhere (the oracle is marked as cheating).
    cheats: ClassVar[bool] = False

    @abc.abstractmethod
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        """Actions for every episode of ``env`` (rows of stopped episodes are ignored)."""

    def wants_stop(self, obs: torch.Tensor, env: Any) -> torch.Tensor | None:
        """(B,) bool of episodes this policy ends before the next move; None: none."""
        return None

    # Persistence ----------------------------------------------------------------------------
    def config_dict(self) -> dict[str, Any]:
        """JSON-able constructor arguments besides tensors."""
        return {}

    def networks(self) -> dict[str, nn.Module]:
        """The policy's learned modules by name; the default :meth:`tensors` and :meth:`from_saved`
        store and restore them, so a network policy only names its networks and constructor arguments."""
        return {}

    def tensors(self) -> dict[str, torch.Tensor]:
        """Learned tensors: every network's state dict, keys prefixed by the network's name."""
        return {
            f"{name}.{key}": value
            for name, network in self.networks().items()
            for key, value in network.state_dict().items()
        }

    @classmethod
    def from_saved(cls, config: dict[str, Any], tensors: dict[str, torch.Tensor]) -> Policy:
        policy = cls(**config)
        for name, network in policy.networks().items():
            prefix = f"{name}."
            network.load_state_dict({k.removeprefix(prefix): v for k, v in tensors.items() if k.startswith(prefix)})
        return policy


def save_policy(policy: Policy, path: Path) -> None:
    """Write ``policy`` to ``path`` (a temporary name, then rename)."""
    if not policy.kind:
        raise TypeError(f"{type(policy).__name__} is not registered with @register_policy")
    path = Path(path)
    staging = path.with_name(f".{path.name}.tmp")
    torch.save({"kind": policy.kind, "config": policy.config_dict(), "tensors": policy.tensors()}, staging)
    staging.replace(path)


def load_policy(path: Path) -> Policy:
    """Read a policy written by :func:`save_policy`."""
    try:
        saved = torch.load(Path(path), weights_only=True)
    except (OSError, RuntimeError, EOFError) as error:
        raise AorError(f"cannot read policy {path}: {error}") from None
    kind = saved.get("kind") if isinstance(saved, dict) else None
    if kind not in POLICY_TYPES:
        raise AorError(f"policy file {path} names unknown kind {kind!r}")
    return POLICY_TYPES[kind].from_saved(saved["config"], saved["tensors"])
