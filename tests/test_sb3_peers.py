"""The Stable-Baselines3 peers: the VecEnv adapter, the networks, training through the method
contract, evaluation, persistence, determinism, and the one-line error without the extra."""

from __future__ import annotations

import importlib
import subprocess
import sys

import numpy as np
import pytest
import torch

from aorbench.config import replace_checked
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.errors import AorError, ConfigError
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import load_policy, save_policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from methods import sb3_peers
from methods.sb3_peers import Config, StableBaselinesPolicy

# Its module fixtures are costly: under pytest-xdist (--dist loadgroup) its tests share one worker.
pytestmark = pytest.mark.xdist_group("test_sb3_peers")

#: Off-policy runs small enough for unit tests: gradient steps from the 33rd transition on.
TINY_OFF_POLICY = {
    "total_timesteps": 96,
    "learning_starts": 32,
    "batch_size": 32,
    "buffer_size": 1_000,
    "hidden_sizes": (32, 32),
    "log_every": 32,
}
#: Two PPO iterations of 32 trajectories with 64 hidden units.
TINY_PPO = {"iterations": 2, "num_envs": 32, "hidden_sizes": (64,), "batch_size": 64, "n_epochs": 2, "log_every": 384}


@pytest.fixture(scope="module")
def sb3():
    return pytest.importorskip("stable_baselines3")


def peer_config(variant: str, overrides: dict) -> Config:
    return replace_checked(Config(), {**sb3_peers.VARIANTS[variant], **overrides})


def train_peer(tracks: TrackSet, variant: str, overrides: dict, seed: int = 0):
    """Train through the method contract, as the harness does; the policy and its record."""
    module = importlib.import_module(catalog.get_entry("sb3").module)
    config = peer_config(variant, overrides)
    spec = module.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, spec.env, num_envs=spec.num_envs, seed=seed)
    record = TrainingRecord()
    return module.train(env, config, seed, record), record


@pytest.fixture(scope="module")
def synth_splits(small_synth) -> tuple[TrackSet, TrackSet]:
    return TrackSet.from_dataset(small_synth, "left", "train"), TrackSet.from_dataset(small_synth, "left", "test")


@pytest.fixture(scope="module")
def trained_ppo(sb3, synth_splits):
    torch.set_num_threads(1)
    return train_peer(synth_splits[0], "ppo", TINY_PPO)


# The adapter: SB3's VecEnv over our vectorised environment -------------------------------------------
@pytest.mark.parametrize("bootstrap", [True, False], ids=["truncation", "end-of-return"])
def test_adapter_steps_like_the_core_and_resets_finished_episodes(sb3, three_class_tracks, bootstrap):
    config = EnvConfig(horizon=2)
    reference = ViewpointPlanningVecEnv(three_class_tracks, config, num_envs=4, seed=5)
    adapter = sb3_peers.make_vec_env(ViewpointPlanningVecEnv(three_class_tracks, config, 4, seed=5), bootstrap)
    assert adapter.observation_space.shape == (3,) and adapter.action_space.shape == (1,)
    assert np.array_equal(adapter.reset(), reference.reset().numpy())

    normalised = np.array([[0.2], [-0.2], [1.0], [0.0]], dtype=np.float32)  # x 512 joint units
    first = reference.step(torch.from_numpy(normalised[:, 0]).double() * 512)
    obs, reward, done, infos = adapter.step(normalised)
    assert np.array_equal(obs, first.obs.numpy()) and np.array_equal(reward, first.reward.numpy())
    assert not done.any() and all(info == {} for info in infos)

    second = reference.step(torch.from_numpy(normalised[:, 0]).double() * 512)
    obs, reward, done, infos = adapter.step(normalised)
    assert done.all() and np.array_equal(reward, second.reward.numpy())
    for row, info in enumerate(infos):
        assert np.array_equal(info["terminal_observation"], second.obs[row].numpy())
        assert info["TimeLimit.truncated"] is bootstrap
    assert (adapter.core.t == 0).all(), "finished episodes start again in the same step"
    starts = three_class_tracks.log_beliefs[adapter.core.frame].softmax(dim=-1)
    assert np.allclose(obs, starts.numpy(), atol=1e-6)
    returns = torch.cat(adapter.finished_returns)
    assert torch.equal(returns, first.reward + second.reward)


def test_adapter_redraws_starting_views_at_the_threshold(sb3, three_class_tracks):
    # Two of the seven frames have a top belief of 0.8 >= 0.75.
    config = EnvConfig(horizon=3, threshold=0.75)
    plain = ViewpointPlanningVecEnv(three_class_tracks, config, num_envs=64, seed=0)
    assert plain.done.any(), "without redraws some episodes would start finished"
    adapter = sb3_peers.make_vec_env(ViewpointPlanningVecEnv(three_class_tracks, config, 64, seed=0), False)
    obs = adapter.reset()
    assert not adapter.core.done.any() and (obs.max(axis=1) < 0.75).all()

    every_view = EnvConfig(horizon=3, threshold=0.3)  # every frame's top belief is at least 1/3
    hopeless = sb3_peers.make_vec_env(ViewpointPlanningVecEnv(three_class_tracks, every_view, 4, seed=0), False)
    with pytest.raises(AorError, match="start at the threshold"):
        hopeless.reset()


# Variants: the paper methods' networks and environments ---------------------------------------------
def linear_shapes(module: torch.nn.Module) -> list[tuple[int, int]]:
    return [(layer.in_features, layer.out_features) for layer in module.modules() if isinstance(layer, torch.nn.Linear)]


def test_variants_build_the_paper_networks(sb3):
    def policy_of(variant: str, n_actions: int | None = None):
        return sb3_peers.build_sb3_policy(variant, 136, peer_config(variant, {}).hidden_sizes, n_actions)

    td3 = policy_of("td3")
    assert linear_shapes(td3.actor) == [(136, 512), (512, 512), (512, 1)]
    assert linear_shapes(td3.critic) == [(137, 512), (512, 512), (512, 1)] * 2
    sac = policy_of("sac")
    assert linear_shapes(sac.critic) == [(137, 512), (512, 512), (512, 1)] * 2
    assert linear_shapes(sac.actor.latent_pi) == [(136, 512), (512, 512)]
    ppo = policy_of("ppo")
    assert linear_shapes(ppo.mlp_extractor.policy_net) + linear_shapes(ppo.action_net) == [(136, 1024), (1024, 1)]
    assert linear_shapes(ppo.mlp_extractor.value_net) + linear_shapes(ppo.value_net) == [(136, 1024), (1024, 1)]
    assert linear_shapes(policy_of("dqn", 10).q_net) == [(136, 512), (512, 512), (512, 10)]


def test_variants_train_on_their_methods_environments():
    td3, ppo, dqn = (sb3_peers.training_env(peer_config(name, {})) for name in ("td3", "ppo", "dqn"))
    assert (td3.env.threshold, td3.env.actions, td3.num_envs) == (0.99, "continuous", 1)
    assert (ppo.env.threshold, ppo.env.actions, ppo.num_envs) == (None, "continuous", 128)
    assert (dqn.env.threshold, dqn.env.actions) == (None, "discrete")
    assert peer_config("ppo", {}).timesteps == 4200 * 12 * 128


def test_profiles_and_variants_are_valid_configs():
    for variant in sb3_peers.VARIANTS:
        for budgets in sb3_peers.PROFILE_BUDGETS.values():
            peer_config(variant, budgets)
    with pytest.raises(ConfigError, match="stochastic policy"):
        peer_config("td3", {"eval_action": "sample"})
    with pytest.raises(ConfigError, match="buffer_size"):
        peer_config("td3", {"buffer_size": 64})


def test_train_rejects_an_env_of_another_action_kind(sb3, three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(), num_envs=1)
    with pytest.raises(ValueError, match="discrete moves"):
        sb3_peers.train(env, peer_config("dqn", TINY_OFF_POLICY), 0, TrainingRecord())


# Training through the contract, evaluation, persistence -------------------------------------------
def test_ppo_peer_trains_evaluates_and_reloads(trained_ppo, synth_splits, tmp_path):
    policy, record = trained_ppo
    curves = record.frame()
    assert curves["step"].tolist() == [384, 768] and (curves["episodes"] == 32).all()
    assert {"episode_reward", "value_loss", "policy_gradient_loss"} <= set(curves.columns)

    test_tracks = synth_splits[1]
    protocol = EvalConfig(max_starts=128)
    evaluation = evaluate(policy, test_tracks, protocol)
    assert evaluation.table["k"].tolist() == list(range(13))
    assert evaluation.table["accuracy"].between(0.0, 1.0).all()

    save_policy(policy, tmp_path / "policy.pt")
    reloaded = load_policy(tmp_path / "policy.pt")
    assert isinstance(reloaded, StableBaselinesPolicy) and reloaded.config_dict() == policy.config_dict()
    obs = ViewpointPlanningVecEnv(test_tracks, EnvConfig(), num_envs=256, seed=1).reset()
    generator = torch.Generator()
    assert torch.equal(reloaded.act(obs, None, generator), policy.act(obs, None, generator))
    assert np.array_equal(evaluate(reloaded, test_tracks, protocol).correct, evaluation.correct)


def test_ppo_peer_can_sample_its_gaussian(trained_ppo, synth_splits):
    policy, _ = trained_ppo
    sampling = StableBaselinesPolicy(
        "ppo", policy.obs_dim, policy.hidden_sizes, policy.max_move, "sample", sb3_policy=policy.sb3_policy
    )
    obs = ViewpointPlanningVecEnv(synth_splits[1], EnvConfig(), num_envs=256, seed=1).reset()
    draws = [sampling.act(obs, None, torch.Generator().manual_seed(7)) for _ in range(2)]
    assert torch.equal(draws[0], draws[1]), "the evaluator's generator alone decides the draw"
    mode = policy.act(obs, None, torch.Generator())
    assert not torch.equal(draws[0], mode) and draws[0].abs().max() <= 512.0


@pytest.mark.parametrize("variant", ["td3", "sac", "dqn"])
def test_off_policy_peers_train_and_reload(sb3, synth_splits, tmp_path, variant):
    policy, record = train_peer(synth_splits[0], variant, TINY_OFF_POLICY)
    curves = record.frame()
    assert curves["step"].tolist() == [32, 64, 96]
    assert curves["n_updates"].iloc[-1] == 96 - 32, "one gradient step per transition after learning_starts"

    obs = ViewpointPlanningVecEnv(synth_splits[1], EnvConfig(), num_envs=64, seed=2).reset()
    actions = policy.act(obs, None, torch.Generator())
    assert actions.shape == (64,)
    if variant == "dqn":
        assert policy.action_kind == "discrete" and actions.dtype == torch.int64
        assert ((actions >= 0) & (actions < 10)).all()
    else:
        assert policy.action_kind == "continuous" and actions.abs().max() <= 512.0
    save_policy(policy, tmp_path / "policy.pt")
    assert torch.equal(load_policy(tmp_path / "policy.pt").act(obs, None, torch.Generator()), actions)


def test_one_seed_gives_one_policy(sb3, synth_splits):
    obs = ViewpointPlanningVecEnv(synth_splits[1], EnvConfig(), num_envs=64, seed=2).reset()

    def actions(seed: int) -> torch.Tensor:
        policy, _ = train_peer(synth_splits[0], "td3", TINY_OFF_POLICY, seed=seed)
        return policy.act(obs, None, torch.Generator())

    first = actions(3)
    assert torch.equal(actions(3), first)
    assert not torch.equal(actions(4), first)


# Without the extra -----------------------------------------------------------------------------------
def test_without_stable_baselines_aorbench_imports_and_a_peer_is_a_one_line_error(tmp_path):
    policy_file = tmp_path / "peer.pt"
    torch.save(
        {
            "kind": "sb3",
            "config": {"algorithm": "td3", "obs_dim": 3, "hidden_sizes": [8], "max_move": 512.0},
            "tensors": {},
        },
        policy_file,
    )
    code = (
        "import sys\n"
        "import methods.sb3_peers as peers\n"
        "from benchmarks.definitions import catalog\n"
        "assert 'stable_baselines3' not in sys.modules, 'imported eagerly'\n"
        "sys.modules['stable_baselines3'] = None  # as if the peers extra were not installed\n"
        "catalog.get_entry('sb3')\n"
        "from aorbench.errors import AorError\n"
        "from aorbench.policy import load_policy\n"
        "from aorbench.record import TrainingRecord\n"
        "for attempt in (lambda: peers.train(None, peers.Config(), 0, TrainingRecord()),\n"
        f"                lambda: load_policy({str(policy_file)!r})):\n"
        "    try:\n"
        "        attempt()\n"
        "    except AorError as error:\n"
        "        print(error)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert len(lines) == 2 and all("pip install 'aorbench[peers]'" in line for line in lines)
