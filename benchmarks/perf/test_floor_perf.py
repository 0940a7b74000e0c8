"""Each method's training step over its floor: the same network passes and optimiser steps alone.

The floor of a step is the arithmetic it cannot avoid: every forward pass its networks make (with
or without gradients), every backward pass and every optimiser step, on inputs of the same shapes,
with a trivial loss (a sum) and nothing around them (no environment, no replay, no minibatch
gathers, no losses of the paper's equations, no statistics). The floor runs on copies of the
method's own networks and optimisers. The step is the method's own code, unchanged. The two
alternate round by round in one test, so that a load that moves over time (a shared machine) hits
both alike; ``extra_info`` and ``results/bench/floor_ratios.csv`` hold the ratio step / floor
(``ratio``: of their median wall times over the rounds; also of their sums and minimums, and
``cpu_ratio`` of their median thread CPU times, which a shared machine's load moves less). Goal:
``ratio`` <= 1.15.

- PPO-DE, one iteration of Algorithm 1 at the paper's sizes (N = 128, T = 12, 136-1024-1, K_A = 1,
  K_C = 10, M = 128): 12 x (mu and sigma forward on 128 states) in the rollout, V forward on the
  13 x 128 states, 12 x (mu and sigma forward and backward, Adam), 120 x (V forward and backward,
  Adam).
- TD3-VTM, two steps of Algorithm 1 (policy delay d = 2: one actor update per two critic updates)
  at the paper's sizes (136-512-512-1 actor, two 137-512-512-1 critics, N = 128): per step the
  behaviour actor on one state, the target actor and both target critics forward on 128, both
  critics forward and backward, Adam; every second step the actor through critic 1 forward and
  backward (gradients for the actor only), Adam, and the two soft target updates.
- DQL, iterations of its loop at the original's sizes (128 episodes, 136-512-512-10, minibatch
  128, SGD with momentum): Q forward on the 128 states (epsilon-greedy), the target network
  forward on 128, Q forward and backward on 128, the SGD step, the target copy every 200
  iterations. DQL's loop lives inside ``dql.train``, so its step is the difference of an 80- and a
  20-iteration ``train`` (the set-up, e.g. the 100k-row buffer, cancels), 60 iterations of which
  all update (the first 10, before 1,280 transitions are stored, are in both).
"""

from __future__ import annotations

import copy
import csv
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from aorbench.config import replace_checked
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.nn import adam, soft_update
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from methods import dql, ppo_de, td3_vtm

RATIOS_CSV = Path("results/bench/floor_ratios.csv")
ROUNDS = {"ppo_de": 20, "td3_vtm": 150, "dql": 5}
DQL_ITERATIONS = (20, 80)  # the two lengths of dql.train whose difference is the step
GOAL = 1.15


# Floors ---------------------------------------------------------------------------------------------
class PPODEFloor:
    """The network passes and Adam steps of one PPO-DE iteration, on copies of a run's networks."""

    def __init__(self, run: ppo_de.PPODE) -> None:
        config = run.config
        self.mean_net, self.value_net = copy.deepcopy(run.mean_net), copy.deepcopy(run.value_net)
        self.std_net = copy.deepcopy(run.std_net)
        self.policy_optimizer = adam([*self.mean_net.parameters(), *self.std_net.parameters()], config.policy_lr)
        self.value_optimizer = adam(self.value_net.parameters(), config.value_lr)
        generator = torch.Generator().manual_seed(1)
        n, obs_dim = config.num_trajectories, run.env.observation_dim
        self.horizon, self.minibatch = config.horizon, config.minibatch_size
        self.obs = torch.rand(config.horizon + 1, n, obs_dim, generator=generator)
        self.minibatches = (config.horizon * n) // config.minibatch_size
        self.batch = torch.rand(config.minibatch_size, obs_dim, generator=generator)
        self.value_epochs = config.value_epochs

    def __call__(self) -> None:
        with torch.no_grad():
            for t in range(self.horizon):  # rollout: mu and sigma on N states per move
                self.mean_net(self.obs[t]), self.std_net(self.obs[t])
            self.value_net(self.obs)  # V on the T + 1 x N states (GAE, targets)
        for _ in range(self.minibatches):  # K_A = 1 epoch of eq. 10
            loss = self.mean_net(self.batch).sum() + self.std_net(self.batch).sum()
            self.policy_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.policy_optimizer.step()
        for _ in range(self.value_epochs * self.minibatches):  # K_C epochs of eq. 12
            loss = self.value_net(self.batch).sum()
            self.value_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.value_optimizer.step()


class TD3VTMFloor:
    """The network passes, Adam steps and soft updates of two TD3-VTM steps (one actor update)."""

    def __init__(self, run: td3_vtm.TD3VTM) -> None:
        config = run.config
        self.actor, self.critics = copy.deepcopy(run.actor), copy.deepcopy(run.critics)
        self.actor_target, self.critic_targets = copy.deepcopy(run.actor_target), copy.deepcopy(run.critic_targets)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_lr)
        self.critic_optimizer = adam(self.critics.parameters(), config.critic_lr)
        self.tau = config.tau
        generator = torch.Generator().manual_seed(1)
        obs_dim = run.env.observation_dim
        self.state = torch.rand(run.env.num_envs, obs_dim, generator=generator)
        self.obs = torch.rand(config.batch_size, obs_dim, generator=generator)
        self.action = torch.rand(config.batch_size, 1, generator=generator)

    def critic_update(self) -> None:
        with torch.no_grad():
            self.actor(self.state)  # line 5: the behaviour policy's move
            next_action = self.actor_target(self.obs)
            for critic in self.critic_targets:
                critic(self.obs, next_action)
        loss = sum(critic(self.obs, self.action).sum() for critic in self.critics)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()

    def __call__(self) -> None:
        self.critic_update()
        self.critic_update()
        actor_params = list(self.actor.parameters())
        loss = self.critics[0](self.obs, self.actor(self.obs)).sum()
        for param, grad in zip(actor_params, torch.autograd.grad(loss, actor_params), strict=True):
            param.grad = grad
        self.actor_optimizer.step()
        soft_update(self.critic_targets, self.critics, self.tau)
        soft_update(self.actor_target, self.actor, self.tau)


class DQLFloor:
    """The network passes and SGD steps of ``iterations`` iterations of DQL's loop (after warm-up)."""

    def __init__(self, env: ViewpointPlanningVecEnv, config: dql.Config, iterations: int) -> None:
        self.q_net = dql.make_q_network(env.observation_dim, config.hidden_sizes, env.n_actions)
        self.target_net = copy.deepcopy(self.q_net).requires_grad_(False)
        self.optimizer = torch.optim.SGD(
            self.q_net.parameters(),
            lr=config.lr,
            momentum=config.momentum,
            dampening=config.momentum_dampening,
            weight_decay=config.weight_decay,
        )
        generator = torch.Generator().manual_seed(1)
        self.obs = torch.rand(config.num_envs, env.observation_dim, generator=generator)
        self.batch = torch.rand(config.batch_size, env.observation_dim, generator=generator)
        self.iterations, self.target_update_every = iterations, config.target_update_every

    def __call__(self) -> None:
        for iteration in range(1, self.iterations + 1):
            with torch.no_grad():
                self.q_net(self.obs)  # epsilon-greedy moves of the 128 episodes
                self.target_net(self.batch)  # TD targets
            loss = self.q_net(self.batch).sum()
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            if iteration % self.target_update_every == 0:
                self.target_net.load_state_dict(self.q_net.state_dict())


# Runs at the paper's sizes -------------------------------------------------------------------------
def ppo_de_run(tracks: TrackSet) -> ppo_de.PPODE:
    config = ppo_de.Config()
    spec = ppo_de.training_env(config)
    run = ppo_de.PPODE(ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs, seed=0), config, seed=0)
    run.iteration()  # warm up (first-call allocations)
    return run


def td3_vtm_two_steps(run: td3_vtm.TD3VTM) -> Callable[[], None]:
    """Steps of ``run`` until it has made two more updates (two steps after the warm-up: one each)."""

    def two_steps() -> None:
        target = run.updates + 2
        while run.updates < target:
            run.iteration()

    return two_steps


# The paired measurement -----------------------------------------------------------------------------
def write_ratio(method: str, row: dict[str, float | str]) -> None:
    """One row per method in ``results/bench/floor_ratios.csv`` (other methods' rows are kept)."""
    rows: dict[str, dict[str, float | str]] = {}
    if RATIOS_CSV.exists():
        with RATIOS_CSV.open(newline="") as handle:
            rows = {line["method"]: line for line in csv.DictReader(handle)}
    rows[method] = {"method": method, **row}
    RATIOS_CSV.parent.mkdir(parents=True, exist_ok=True)
    with RATIOS_CSV.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[method]))
        writer.writeheader()
        writer.writerows(rows[name] for name in sorted(rows))


def paired(
    benchmark, method: str, step: Callable[[], tuple[float, float] | None], floor: Callable[[], None], unit: str
) -> None:
    """Benchmark ``step`` and ``floor`` alternately; record step / floor in extra_info and the CSV.
    A ``step`` that returns (wall, CPU) seconds is timed by what it returns (DQL's difference)."""
    if benchmark.disabled:  # one untimed call, no warm-up rounds to drop: no ratio to record
        pytest.skip("a floor ratio needs its timed rounds: run with --benchmark-enable (tox -e bench)")
    wall: dict[str, list[float]] = {"step": [], "floor": []}
    cpu: dict[str, list[float]] = {"step": [], "floor": []}  # this thread's CPU time: less load-dependent

    def both() -> None:
        for name, work in (("step", step), ("floor", floor)):
            start, start_cpu = time.perf_counter(), time.thread_time()
            own = work()  # a step may time itself: (wall, CPU) seconds
            wall_s, cpu_s = own if own is not None else (time.perf_counter() - start, time.thread_time() - start_cpu)
            wall[name].append(wall_s)
            cpu[name].append(cpu_s)

    benchmark.pedantic(both, rounds=ROUNDS[method], warmup_rounds=2)
    step_s, floor_s = wall["step"][2:], wall["floor"][2:]  # without the warm-up rounds
    step_cpu, floor_cpu = cpu["step"][2:], cpu["floor"][2:]
    row = {
        "unit": unit,
        "step_ms": round(1e3 * statistics.median(step_s), 3),
        "floor_ms": round(1e3 * statistics.median(floor_s), 3),
        "ratio": round(statistics.median(step_s) / statistics.median(floor_s), 3),
        "ratio_of_sums": round(sum(step_s) / sum(floor_s), 3),
        "ratio_of_minimums": round(min(step_s) / min(floor_s), 3),
        "cpu_ratio": round(statistics.median(step_cpu) / statistics.median(floor_cpu), 3),
        "rounds": len(step_s),
        "goal": GOAL,
    }
    benchmark.extra_info.update({k: v for k, v in row.items() if k != "unit"})
    write_ratio(method, row)


@pytest.mark.benchmark(group="floor-ppo-de")
def test_ppo_de_iteration_over_its_floor(benchmark, synth_train):
    run = ppo_de_run(synth_train)
    floor = PPODEFloor(run)
    floor()

    def one_iteration() -> None:  # its training-record row is not a (wall, CPU) pair: time it here
        run.iteration()

    paired(benchmark, "ppo_de", one_iteration, floor, "one iteration of Algorithm 1")


@pytest.mark.benchmark(group="floor-td3-vtm")
def test_td3_vtm_steps_over_their_floor(benchmark, filled_td3_vtm):
    run = filled_td3_vtm()
    floor = TD3VTMFloor(run)
    floor()
    paired(benchmark, "td3_vtm", td3_vtm_two_steps(run), floor, "two steps of Algorithm 1 (one actor update)")


@pytest.mark.benchmark(group="floor-dql")
def test_dql_iterations_over_their_floor(benchmark, synth_train):
    config = dql.Config()
    spec = dql.training_env(config)
    env = ViewpointPlanningVecEnv(synth_train, spec.env, spec.num_envs, seed=0)
    short, long = DQL_ITERATIONS

    def difference() -> tuple[float, float]:
        """(wall, CPU) seconds of a ``long`` minus a ``short`` training: ``long - short`` iterations."""
        times = []
        for iterations in (short, long):
            start, start_cpu = time.perf_counter(), time.thread_time()
            dql.train(env, replace_checked(config, {"iterations": iterations}), 0, TrainingRecord())
            times.append((time.perf_counter() - start, time.thread_time() - start_cpu))
        return times[1][0] - times[0][0], times[1][1] - times[0][1]

    floor = DQLFloor(env, config, long - short)
    floor()
    paired(benchmark, "dql", difference, floor, f"{long - short} iterations of its loop")
