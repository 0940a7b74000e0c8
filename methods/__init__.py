"""The learning methods, one module each, and the registry that makes them visible everywhere.

A method module exposes:

- ``Config``: a frozen dataclass whose defaults are the paper's values (each field's docstring
  cites the section), with ``__post_init__`` range checks;
- ``VARIANTS: dict[str, dict]``: variant name -> ``Config`` overrides (ablations are variants of
  one module, never copies); ``DEFAULT_VARIANT`` names the paper's own configuration;
- ``PROFILE_BUDGETS: dict[str, dict]``: for the ``smoke`` and ``quick`` profiles, the budget
  overrides (steps, iterations, passes) that shrink a run; ``paper`` uses the defaults. A profile
  only scales budgets, never semantics;
- ``training_env(config) -> TrainingEnv``: the environment the method trains on (its horizon,
  reward tie rule, threshold, action kind, number of parallel episodes);
- ``train(env, config, seed, record) -> Policy``: trains from ``seed`` alone (every random draw
  from generators seeded by it) on a :class:`~aorbench.env.ViewpointPlanningVecEnv` (or any env
  with the same declared interface), logging curves into ``record``
  (:class:`~aorbench.record.TrainingRecord`); the returned policy is registered with
  :func:`~aorbench.policy.register_policy` so runs can store and reload it (a network policy
  names its modules in ``networks()`` and its constructor arguments in ``config_dict()``; the
  base class saves and restores the weights);
- ``PAPER``: the paper's short citation, and ``INTERPRETATIONS: dict[str, str]``: for every
  ``Config`` field where the paper is ambiguous, why the default was chosen (the report's
  "deviations and interpretations" section is built from these). An interpretation every method
  shares is written once beside what it interprets (the boundary rule:
  :data:`aorbench.evaluate.BOUNDARY_INTERPRETATION`) and cited;
- optional ``REPORT_WORDS: dict[str, str]``: what the report says about the method, the captions
  of its hyper-parameter table (``"hyperparameters"``) and of its variants table (``"variants"``;
  PPO-DE's names its Table 2 components there). Generic code never special-cases a method.

Adding a method is one module plus one line in :data:`METHOD_MODULES`. This table is the
registration, not a registry: :mod:`benchmarks.definitions.catalog` is the one place that looks methods up
(and checks a module against this contract).
"""

from __future__ import annotations

from dataclasses import dataclass

from aorbench.env import EnvConfig

#: name -> module path. The one registration line of a new method goes here.
METHOD_MODULES: dict[str, str] = {
    "ppo_de": "methods.ppo_de",
    "sb3": "methods.sb3_peers",
    "td3_vtm": "methods.td3_vtm",
    "etrpo": "methods.etrpo",
    "reps": "methods.reps",
    "dql": "methods.dql",
}


@dataclass(frozen=True)
class TrainingEnv:
    """What a method needs of its training environment."""

    env: EnvConfig
    num_envs: int = 1

