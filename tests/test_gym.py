"""Gymnasium registration, env_checker, the vector form, and a Stable-Baselines3 agent on it."""

from __future__ import annotations

import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aorbench  # noqa: F401  (registers aor/ViewpointPlanning-v0)
from aorbench.errors import AorError
from tests.conftest import SMALL_SYNTH


@pytest.fixture
def small_env_kwargs(small_synth):
    return {"dataset": small_synth, "arm": "left", "split": "test"}


def test_passes_env_checker(small_env_kwargs):
    env = gymnasium.make("aor/ViewpointPlanning-v0", **small_env_kwargs)
    check_env(env.unwrapped, skip_render_check=True)
    discrete = gymnasium.make("aor/ViewpointPlanning-v0", actions="discrete", **small_env_kwargs)
    check_env(discrete.unwrapped, skip_render_check=True)


def test_reset_at_chosen_frame_and_info(small_env_kwargs):
    env = gymnasium.make("aor/ViewpointPlanning-v0", T=3, **small_env_kwargs)
    obs, info = env.reset(seed=0, options={"track": 2, "frame": 5})
    assert info["track"] == 2 and info["frame"] == 5
    assert set(info) == {"track", "frame", "position", "label", "entropy"}
    assert obs.dtype == np.float32 and obs.sum() == pytest.approx(1.0, abs=1e-5)
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.array([64.0], dtype=np.float32))
        assert reward in (-1.0, 0.0, 1.0)
        done, steps = terminated or truncated, steps + 1
    assert steps == 3 and truncated
    with pytest.raises(AorError, match="no frame 100000"):
        env.reset(options={"track": 0, "frame": 100000})


def test_vector_form_autoresets(small_env_kwargs):
    vec = gymnasium.make_vec(
        "aor/ViewpointPlanning-v0", num_envs=8, vectorization_mode="vector_entry_point", T=2, **small_env_kwargs
    )
    obs, _ = vec.reset(seed=1)
    assert obs.shape == (8, 24)
    ends = []
    for _ in range(6):
        obs, _reward, _terminated, truncated, _ = vec.step(vec.action_space.sample())
        ends.append(truncated.copy())
    # T = 2: truncation after moves 2 and 5 (move 3 is the reset step under NEXT_STEP autoreset).
    assert [e.all() for e in ends] == [False, True, False, False, True, False]


def test_make_in_a_fresh_interpreter():
    code = (
        "import gymnasium, aorbench\n"
        "env = gymnasium.make('aor/ViewpointPlanning-v0', dataset='synth', arm='left', split='test',\n"
        f"                     dataset_options={SMALL_SYNTH!r})\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape[0], info['label'] >= 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["24", "True"]


def test_stable_baselines3_trains_on_it(small_env_kwargs):
    sb3 = pytest.importorskip("stable_baselines3")
    env = gymnasium.make("aor/ViewpointPlanning-v0", **small_env_kwargs)
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
