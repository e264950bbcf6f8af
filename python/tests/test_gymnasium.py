"""navfi's policies in an environment navfi did not write: a Grid World DQN trained by navfi,
written as ONNX, walking Gymnasium's own FrozenLake on the same map."""

import json
import pathlib
import subprocess

import gymnasium as gym
import numpy as np

import navfi

ROOT = pathlib.Path(__file__).resolve().parents[2]

# navfi's actions are Up, Down, Left, Right (its Q-values in that order); FrozenLake numbers
# them 0 left, 1 down, 2 right, 3 up.
TO_FROZEN_LAKE = [3, 1, 0, 2]


def trained_dqn(navfi_bin, model):
    """`navfi gridworld train` of a DQN on the low map, written as ONNX to ``model``: its JSON."""
    run = subprocess.run(
        [navfi_bin, "gridworld", "train", "--map", "low", "--agent", "dqn", "--onnx", str(model), "--json"],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(run.stdout)


def low_map():
    """The low map's rows, as FrozenLake writes them (F for a free cell)."""
    rows = [line for line in (ROOT / "maps/low.txt").read_text().splitlines() if line and not line.startswith("#")]
    return [row.replace(".", "F") for row in rows]


def test_a_navfi_dqn_walks_frozenlake_on_the_path_it_walks_in_navfis_grid_world(navfi_bin, tmp_path):
    model = tmp_path / "low-dqn.onnx"
    trained = trained_dqn(navfi_bin, model)
    assert trained["success"]
    settings = trained["settings"]
    # The policy in the formats it was trained in: the words navfi's greedy rollout read.
    policy = navfi.Policy.load(
        str(model), weight_format=settings["weight_format"], activation_format=settings["activation_format"]
    )
    desc = low_map()
    env = gym.make("FrozenLake-v1", desc=desc, is_slippery=False)
    cols = len(desc[0])
    state, _ = env.reset(seed=0)
    path = [[int(state) // cols, int(state) % cols]]
    reward, done = 0.0, False
    while not done and len(path) <= settings["eval_step_cap"]:
        one_hot = np.zeros(env.observation_space.n, dtype=np.float32)
        one_hot[state] = 1.0
        state, reward, terminated, truncated, _ = env.step(TO_FROZEN_LAKE[policy.act(one_hot)])
        path.append([int(state) // cols, int(state) % cols])
        done = terminated or truncated
    assert reward == 1.0
    assert path == trained["path"]
    assert len(path) - 1 == trained["steps_to_goal"]


def test_faults_from_a_campaigns_trial_seeds_give_its_records_on_frozenlake(navfi_bin, tmp_path):
    """The cross-check under faults: navfi's native Grid World campaign of the exported policy
    (weight bit flips and stuck-at bits at two rates, 10 repetitions a point) against the
    same faults, drawn from each stored trial's seed, in navfi.Policy walking FrozenLake: the
    same faults applied, the same outcome, the same steps, trial by trial."""
    model = tmp_path / "low-dqn.onnx"
    settings = trained_dqn(navfi_bin, model)["settings"]
    weights, activations, cap = settings["weight_format"], settings["activation_format"], settings["eval_step_cap"]
    campaign = tmp_path / "cross.toml"
    campaign.write_text(
        "[campaign]\nname = \"cross\"\nseed = 5\nrepetitions = 10\n"
        "[system]\nenv = \"gridworld\"\nmap = \"low\"\nagent = \"onnx\"\npolicy = \"low-dqn.onnx\"\n"
        f"format = \"{weights}\"\nactivation_format = \"{activations}\"\n"
        "[evaluation]\nstage = \"inference\"\n"
        "[[sweep]]\nmodel = [\"flip\", \"stuck0\", \"stuck1\"]\nber = [0.01, 0.05]\nsite = \"*.weights\"\n"
    )
    store = tmp_path / "cross.sqlite"
    subprocess.run([navfi_bin, "run", str(campaign), "--store", str(store)], check=True, capture_output=True)
    exported = subprocess.run([navfi_bin, "export", str(store), "--json"], check=True, capture_output=True, text=True)
    records = json.loads(exported.stdout)
    assert len(records) == 60
    desc = low_map()
    outcomes = set()
    for record in records:
        policy = navfi.Policy.load(str(model), weight_format=weights, activation_format=activations)
        faults = policy.inject(record["point"], seed=record["seed"])
        env = gym.make("FrozenLake-v1", desc=desc, is_slippery=False, max_episode_steps=cap)
        state, _ = env.reset(seed=0)
        steps, reward, done = 0, 0.0, False
        while not done:
            one_hot = np.zeros(env.observation_space.n, dtype=np.float32)
            one_hot[state] = 1.0
            state, reward, terminated, truncated, _ = env.step(TO_FROZEN_LAKE[policy.act(one_hot)])
            steps += 1
            done = terminated or truncated
        trial = f"{record['point']} #{record['repetition']}"
        assert len(faults) == record["faults_applied"], trial
        assert (reward == 1.0) == record["metrics"]["success"], trial
        assert steps == record["metrics"]["steps"], trial
        outcomes.add(record["metrics"]["success"])
    # Faults that change outcomes and faults that do not: the check compares both.
    assert outcomes == {True, False}
