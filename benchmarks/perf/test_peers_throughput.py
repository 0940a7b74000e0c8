"""Our methods beside Stable-Baselines3: env steps per second, same environment, same networks, one run.

Run with ``pytest benchmarks/perf/test_peers_throughput.py --benchmark-enable`` (one torch thread).
Both sides train on the same train split (default synth data set, left arm, 136 objects) through
the same vectorised environment; SB3 steps it through :class:`methods.sb3_peers.EpisodeBatchAdapter`,
exactly as an ``sb3`` peer run does.

- ``td3``: TD3-VTM's training step (variant ``ours``: prioritized replay at K = 1e6, eq. 7-12) against
  SB3's TD3 (uniform replay at 1e6), both with the actor 136-512-512-1 and twin critics
  137-512-512-1 (checked below), batch 128, one episode, one gradient step per transition, the
  policy and targets updated every second step; the buffers hold 5,000 real transitions.
  Target: ours at least 1.5x SB3.
- ``ppo``: one PPO-DE iteration (12 moves x 128 trajectories, 1 policy epoch and 10 value epochs in
  minibatches of 128, networks 136-1024-1) against SB3's PPO doing equal work: the same rollout,
  and 6 epochs, because each SB3 minibatch runs its policy and its value network together
  (6 x 12 x 2 = 144 minibatch passes through a 136-1024-1 network, as PPO-DE's 12 x 2 for mean
  and sigma plus 120 x 1 for the value). SB3 at PPO-DE's 10 epochs (240 passes) is reported too.
  Target: ours at least on par with SB3 at equal work.

Absolute times on these shared machines drift by 30-50% from run to run, so the two sides are
interleaved: before each benchmarked round of ours, the benchmark's setup runs one round of each
SB3 reference and times it. ``extra_info`` holds both rates (median over rounds) and their ratio.

Measured here on an idle 2-core Intel Xeon (AMX), one torch thread, fp32 (run of 2026-12-14):

    td3   TD3-VTM  53.3 env steps/s    SB3 TD3  42.7             ratio 1.25  (target 1.5)
    ppo   PPO-DE   4352 env steps/s    SB3 PPO  3295 (6 epochs)  ratio 1.32  (target 1.0)
                                       SB3 PPO  2105 (10 ep.)    ratio 2.07

and earlier on a shared AMD EPYC at a load average of 8-10 (absolute rates several times lower):
td3 ratio 1.13-1.15, ppo 1.27-1.35 (6 epochs), 2.11-2.15 (10 epochs).

Where the TD3 time goes (torch.profiler, 50 TD3-VTM steps after 5,000 stored, idle Xeon; one
update 12.4 ms timed alone, more inside this benchmark's interleaving with SB3): matrix products
62% (21 addmm and 14 mm per update: the forward passes of the six networks and the backward
passes of the critics and the actor; the actor's pass through the critic computes no critic
weight gradients), fused Adam 10%, the soft target updates 2%, ReLU and its backward 4.5%, and
the rest small elementwise ops and autograd bookkeeping; the sum-tree's sampling and priority
updates under 3%. On the EPYC, cProfile put the shared network arithmetic at three quarters of
both sides' time (5.7 s of 7.7 s for TD3-VTM, 6.6 s of 9.6 s for SB3), SB3's extra being its
per-tensor Adam (1.2 s against 0.3 s fused) and Python (module attribute sets, numpy replay,
logger). With the arithmetic shared, ours could reach at most SB3's time over that arithmetic even
with no overhead of its own: 9.6 / 6.6 = 1.45 on the EPYC, under the 1.5x target.
``--precision bf16`` (1.2x faster TD3-VTM updates on AMX, see test_precision_perf.py) is not
counted, since SB3 runs fp32.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import pytest

from aorbench.config import replace_checked
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.tracks import TrackSet
from methods import sb3_peers

pytest.importorskip("stable_baselines3")

STORED = 5_000
"""Transitions in each replay buffer when TD3 timing starts."""
MOVES_PER_ROUND = 32
"""TD3 transitions (with their gradient steps) per timed round."""
TD3_ROUNDS = 10
PPO_ROUNDS = 6
PPO_EQUAL_PASS_EPOCHS = 6
"""SB3 PPO epochs that make its minibatch passes equal to PPO-DE's (see the module docstring)."""


class Interleaved:
    """Rounds of ours (the benchmark's target) alternating with rounds of each SB3 reference
    (the benchmark's setup), every round timed here so the ratio comes from the same minutes."""

    def __init__(self, ours: Callable[[], None], references: dict[str, Callable[[], None]]) -> None:
        self.ours = ours
        self.references = references
        self.seconds: dict[str, list[float]] = {"ours": [], **{name: [] for name in references}}

    @staticmethod
    def timed(run: Callable[[], None]) -> float:
        start = time.perf_counter()
        run()
        return time.perf_counter() - start

    def setup(self) -> None:
        for name, run in self.references.items():
            self.seconds[name].append(self.timed(run))

    def target(self) -> None:
        self.seconds["ours"].append(self.timed(self.ours))

    def steps_per_second(self, moves_per_round: int) -> dict[str, float]:
        return {name: moves_per_round / statistics.median(times) for name, times in self.seconds.items()}


def parameter_count(module) -> int:
    return sum(parameter.numel() for parameter in module.parameters())


def sb3_model(tracks: TrackSet, variant: str, overrides: dict) -> tuple[sb3_peers.Config, object]:
    """An SB3 model of peer ``variant`` on its own training environment over ``tracks``."""
    config = replace_checked(sb3_peers.Config(), {**sb3_peers.VARIANTS[variant], **overrides})
    spec = sb3_peers.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, spec.env, num_envs=spec.num_envs, seed=0)
    vec_env = sb3_peers.make_vec_env(env, config.bootstrap_at_horizon)
    return config, sb3_peers.build_model(config, vec_env, seed=0)


def sb3_round(model, timesteps: int) -> Callable[[], None]:
    def run() -> None:
        model.learn(total_timesteps=timesteps, reset_num_timesteps=False)

    return run


@pytest.mark.benchmark(group="peers-td3")
def test_td3_vtm_step_beside_sb3_td3(benchmark, synth_train):
    td3_vtm = pytest.importorskip("methods.td3_vtm")
    ours_config = replace_checked(td3_vtm.Config(), {"learning_starts": STORED})
    ours_spec = td3_vtm.training_env(ours_config)
    env = ViewpointPlanningVecEnv(synth_train, ours_spec.env, num_envs=ours_spec.num_envs, seed=0)
    run = td3_vtm.TD3VTM(env, ours_config, seed=0)

    peer_config, model = sb3_model(synth_train, "td3", {"learning_starts": STORED})
    assert sb3_peers.training_env(peer_config) == ours_spec, "both sides must train on the same environment"
    assert parameter_count(model.actor) == parameter_count(run.actor)
    assert parameter_count(model.critic) == parameter_count(run.critics)
    assert (model.batch_size, model.policy_delay) == (ours_config.batch_size, ours_config.policy_delay)

    while run.transitions < STORED + MOVES_PER_ROUND:  # fill the buffer, then the first updates
        run.iteration()
    model.learn(total_timesteps=STORED + MOVES_PER_ROUND)
    assert run.updates > 0 and model._n_updates > 0

    def ours_round() -> None:
        target = run.transitions + MOVES_PER_ROUND
        while run.transitions < target:
            run.iteration()

    rounds = Interleaved(ours_round, {"sb3_td3": sb3_round(model, MOVES_PER_ROUND)})
    benchmark.pedantic(rounds.target, setup=rounds.setup, rounds=TD3_ROUNDS)
    rates = rounds.steps_per_second(MOVES_PER_ROUND)
    benchmark.extra_info.update(
        ours_env_steps_per_s=rates["ours"],
        sb3_td3_env_steps_per_s=rates["sb3_td3"],
        ratio_ours_to_sb3_td3=rates["ours"] / rates["sb3_td3"],
        target_ratio=1.5,
    )


@pytest.mark.benchmark(group="peers-ppo")
def test_ppo_de_iteration_beside_sb3_ppo(benchmark, synth_train):
    ppo_de = pytest.importorskip("methods.ppo_de")
    ours_config = ppo_de.Config()
    ours_spec = ppo_de.training_env(ours_config)
    env = ViewpointPlanningVecEnv(synth_train, ours_spec.env, num_envs=ours_spec.num_envs, seed=0)
    run = ppo_de.PPODE(env, ours_config, seed=0)

    equal_config, equal_passes = sb3_model(synth_train, "ppo", {"n_epochs": PPO_EQUAL_PASS_EPOCHS})
    same_config, same_epochs = sb3_model(synth_train, "ppo", {"n_epochs": ours_config.value_epochs})
    assert sb3_peers.training_env(equal_config) == ours_spec, "both sides must train on the same environment"
    assert parameter_count(equal_passes.policy.value_net) + parameter_count(
        equal_passes.policy.mlp_extractor.value_net
    ) == parameter_count(run.value_net)
    moves = ours_config.horizon * ours_config.num_trajectories
    minibatches = moves // ours_config.minibatch_size
    ours_passes = (2 * ours_config.policy_epochs + ours_config.value_epochs) * minibatches  # mean + sigma, value
    assert 2 * PPO_EQUAL_PASS_EPOCHS * (moves // equal_config.batch_size) == ours_passes  # policy + value
    assert same_config.n_epochs == ours_config.value_epochs

    run.iteration()  # warm up (first-call allocations) on both sides
    equal_passes.learn(total_timesteps=moves)
    same_epochs.learn(total_timesteps=moves)

    rounds = Interleaved(
        run.iteration,
        {"sb3_ppo_equal_passes": sb3_round(equal_passes, moves), "sb3_ppo_same_epochs": sb3_round(same_epochs, moves)},
    )
    benchmark.pedantic(rounds.target, setup=rounds.setup, rounds=PPO_ROUNDS)
    rates = rounds.steps_per_second(moves)
    benchmark.extra_info.update(
        ours_env_steps_per_s=rates["ours"],
        sb3_ppo_equal_passes_env_steps_per_s=rates["sb3_ppo_equal_passes"],
        sb3_ppo_same_epochs_env_steps_per_s=rates["sb3_ppo_same_epochs"],
        ratio_ours_to_sb3_ppo_equal_passes=rates["ours"] / rates["sb3_ppo_equal_passes"],
        ratio_ours_to_sb3_ppo_same_epochs=rates["ours"] / rates["sb3_ppo_same_epochs"],
        target_ratio=1.0,
    )
