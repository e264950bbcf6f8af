"""The Gymnasium environments: registered, valid, and the simulators' own transitions."""

import time

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import navfi  # noqa: F401 - registers the environments


def test_grid_world_passes_check_env_and_follows_the_map():
    env = gym.make("navfi/GridWorld-v0", map="middle")
    check_env(env.unwrapped)
    tiny = gym.make("navfi/GridWorld-v0", map="S.H\n..G\n").unwrapped
    state, info = tiny.reset(seed=0)
    assert state == 0 and info["position"] == (0, 0)
    assert tiny.step(0)[:3] == (0, 0.0, False)  # up: off the grid, stays put
    assert tiny.step(3)[:3] == (1, 0.0, False)  # right
    state, reward, terminated, truncated, info = tiny.step(3)  # into hell
    assert (state, reward, terminated, info["outcome"]) == (2, -1.0, True, "hell")
    tiny.reset()
    for action in (1, 3, 3):  # down, right, right: the goal
        state, reward, terminated, _, info = tiny.step(action)
    assert (reward, terminated, info["outcome"]) == (1.0, True, "goal")


def test_grid_world_ansi_render_draws_the_map_with_the_agent():
    env = gym.make("navfi/GridWorld-v0", map="middle", render_mode="ansi").unwrapped
    env.reset(seed=0)
    assert env.render() == "A..H.\n.H...\n...H.\n.....\n..H.G\nstate 0 (row 0, col 0) after 0 steps\n"
    env.step(1)  # down
    assert env.render() == "S..H.\nAH...\n...H.\n.....\n..H.G\nstate 5 (row 1, col 0) after 1 step\n"


def test_grid_world_random_rollout_truncates_at_its_cap():
    env = gym.make("navfi/GridWorld-v0", map="S...\n....\n...G\n", max_steps=5)
    env.reset(seed=1)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        if terminated or truncated:
            break
    assert steps <= 5


def test_drone_passes_check_env_and_flies(capsys):
    env = gym.make("navfi/Drone-v0", map="vanleer")
    check_env(env.unwrapped)
    obs, info = env.reset(seed=3, options={"spawn": 0})
    assert obs.shape == (103, 103, 3) and obs.dtype == np.uint8 and info["spawn"] == 0
    assert obs.std() > 5  # an image, not a blank frame
    start, steps, total = time.perf_counter(), 0, 0.0
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(12)  # straight ahead
        steps += 1
        assert reward == -1.0 or 0.0 < reward <= 1.0
        if terminated or truncated:
            assert info["collided"] or truncated
            break
    rate = steps / (time.perf_counter() - start)
    assert info["distance"] > 0 and info["mean_safe_flight"] > 0
    with capsys.disabled():
        print(f"\nnavfi/Drone-v0: {rate:.0f} steps/s from Python")
    # Same seed, same flight.
    first = env.reset(seed=9)[0]
    a = [env.step(k % 25)[0] for k in range(5)]
    assert (env.reset(seed=9)[0] == first).all()
    b = [env.step(k % 25)[0] for k in range(5)]
    assert all((x == y).all() for x, y in zip(a, b))
