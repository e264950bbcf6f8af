"""navfi's own drone policy from Python: Policy.load of a C3F2 policy file, the
observation conversions of Policy.preprocess, and Drone-v0's policy-input observations."""

import json
import subprocess

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navfi

from conftest import ROOT

DRONE_POLICY = ROOT / "models/drone-long.navfi"


def fly(env, policy, observe, seed, cap=150):
    """Distance of one flight of ``policy`` in ``env`` from spawn 2 (at most ``cap`` steps)."""
    observation, _ = env.reset(seed=seed, options={"spawn": 2})
    for _ in range(cap):
        observation, _, terminated, truncated, info = env.step(policy.act(observe(observation)))
        if terminated or truncated:
            break
    return info["distance"]


def test_the_drone_policy_file_loads_with_the_sites_campaigns_name(navfi_bin, tmp_path):
    policy = navfi.Policy.load(DRONE_POLICY)
    assert policy.input_shape == [1, 3, 103, 103]
    listed = json.loads(subprocess.run([navfi_bin, "sites", str(DRONE_POLICY), "--json"], check=True, capture_output=True).stdout)
    assert [s["name"] for s in policy.sites()] == [s["name"] for s in listed if s["kind"] != "guard"]
    assert [s["shape"] for s in policy.sites()][:2] == [[96, 3, 7, 7], [96]]
    assert repr(policy).endswith("10 parameter sites (1280025 words, Q(1,4,11)), 8 inference sites (Q(1,7,8))>"), repr(policy)
    # The same network exported to ONNX and imported in its formats gives the same Q-values
    # to the bit, faults included (the same sites, so the same seed strikes the same words).
    onnx = tmp_path / "c3f2.onnx"
    subprocess.run([navfi_bin, "drone", "export-onnx", "--policy", str(DRONE_POLICY), "-o", str(onnx)], check=True, capture_output=True)
    exported = navfi.Policy.load(onnx, weight_format="q1.4.11", activation_format="q1.7.8")
    env = gym.make("navfi/Drone-v0", map="long")
    frame, _ = env.reset(seed=3)
    x = policy.preprocess(frame)
    assert x.shape == (1, 3, 103, 103) and x.dtype == np.float32
    np.testing.assert_array_equal(policy.q_values(x), exported.q_values(x))
    faults = policy.inject("stuck1:count=20:bits=14:site=fc2.weights", seed=5)
    assert len(faults) == 20 and {r["site"] for r in faults.rows()} == {"fc2.weights"}
    assert not np.array_equal(policy.q_values(x), exported.q_values(x))
    policy.undo()
    np.testing.assert_array_equal(policy.q_values(x), exported.q_values(x))


def test_a_raw_frame_is_refused_and_the_preprocessed_one_flies():
    policy = navfi.Policy.load(DRONE_POLICY)
    env = gym.make("navfi/Drone-v0", map="long")
    frame, _ = env.reset(seed=1, options={"spawn": 2})
    # The uint8 frame flattened would run, and fly into the first wall: refused instead.
    with pytest.raises(ValueError, match="preprocess"):
        policy.act(frame)
    with pytest.raises(ValueError, match="preprocess"):
        policy.q_values(frame.astype(np.float32))  # height x width x channel is not the input's layout
    flown = fly(env, policy, policy.preprocess, seed=1)
    # The environment's own policy-input observations are the same values, to the bit.
    direct = gym.make("navfi/Drone-v0", map="long", observation="policy")
    observation, _ = direct.reset(seed=1, options={"spawn": 2})
    np.testing.assert_array_equal(observation, policy.preprocess(frame)[0])
    assert fly(direct, policy, lambda o: o, seed=1) == flown
    # From this spawn the policy flies the whole cap, 150 steps of 0.4 m (its frames fed
    # flattened as they come, height x width x channel, it flew 5.7 m).
    assert flown > 50.0, flown


def test_drone_v0_with_policy_observations_passes_gymnasiums_checker():
    env = gym.make("navfi/Drone-v0", map="vanleer", observation="policy", max_steps=20).unwrapped
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (3, 103, 103) and env.observation_space.dtype == np.float32
    with pytest.raises(ValueError, match="observation 'pixels'"):
        gym.make("navfi/Drone-v0", observation="pixels")


def test_a_grid_world_state_becomes_the_one_hot_input():
    policy = navfi.Policy.load(ROOT / "crates/navfi-nn/tests/onnx/grid.onnx")
    env = gym.make("navfi/GridWorld-v0", map="middle")
    state, _ = env.reset(seed=0)
    x = policy.preprocess(state)
    np.testing.assert_array_equal(x.reshape(-1), np.eye(25, dtype=np.float32)[state])
    assert policy.act(x) == policy.act(np.eye(25, dtype=np.float32)[state])
    np.testing.assert_array_equal(policy.preprocess(np.eye(25)[7]).reshape(-1), np.eye(25, dtype=np.float32)[7])
    with pytest.raises(ValueError, match="25 cells"):
        policy.preprocess(25)
    with pytest.raises(ValueError, match="shape \\(3,\\)"):
        policy.preprocess(np.zeros(3))
