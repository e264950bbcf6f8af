"""Trains the shipped Gymnasium policies (Double DQN, numpy only) and writes them as ONNX.

    python models/gymnasium/train_dqn.py doorkey   # MiniGrid-DoorKey-5x5-v0
    python models/gymnasium/train_dqn.py highway   # highway-fast-v0

Each task's settings (environment, preprocessing, network, hyper-parameters, seed) are in
TASKS below; the observation is preprocessed by navfi's own driver code
(``navfi.gym_campaign.preprocessor``) from the same declaration the shipped campaign makes,
so the policy is trained on exactly the inputs a campaign feeds it. The network is a
two-hidden-layer ReLU MLP written as ONNX Gemm/Relu nodes (what ``navfi sites`` lists as
fc1/fc2/fc3 weights and biases); its Q-values are computed in float32 during training (the
campaign quantizes them to its formats). At the end the greedy policy is evaluated over
100 episodes with seeds apart from training's, and a JSON line with the wall time, the
steps and the fault-free success is printed (models/gymnasium/README.md records it).

Needs numpy, gymnasium, onnx, and the task's package (minigrid, highway-env).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Dict, List

import numpy as np

from navfi import gym_campaign

TASKS: Dict[str, Dict[str, Any]] = {
    "doorkey": {
        "settings": {
            "id": "MiniGrid-DoorKey-5x5-v0",
            "module": "minigrid",
            "kwargs": {},
            "wrappers": ["minigrid.wrappers:ImgObsWrapper"],
            "observation": {"transpose_hwc_to_chw": True, "scale": 0.1},
            "action": "argmax",
        },
        "success": lambda total, info, terminated: total > 0,
        "hidden": 64,
        "steps": 300_000,
        "learning_starts": 5_000,
        "epsilon": (1.0, 0.05, 150_000),
        "gamma": 0.99,
        "learning_rate": 5e-4,
        "batch": 64,
        "replay": 100_000,
        "target_sync": 1_000,
        "learn_every": 2,
        "seed": 2026,
        "output": "models/gymnasium/minigrid-doorkey-dqn.onnx",
    },
    "highway": {
        "settings": {
            "id": "highway-fast-v0",
            "module": "highway_env",
            "kwargs": {},
            "wrappers": [],
            "observation": {"scale": 1.0},
            "action": "argmax",
        },
        "success": lambda total, info, terminated: not info.get("crashed", False),
        "hidden": 64,
        "steps": 15_000,
        "learning_starts": 500,
        "epsilon": (1.0, 0.05, 7_500),
        "gamma": 0.8,
        "learning_rate": 5e-4,
        "batch": 32,
        "replay": 15_000,
        "target_sync": 50,
        "learn_every": 1,
        "seed": 2026,
        "output": "models/gymnasium/highway-dqn.onnx",
    },
}


class Mlp:
    """inputs -> hidden -> hidden -> actions, ReLU, float32, with Adam."""

    def __init__(self, sizes: List[int], rng: np.random.Generator):
        self.weights = [rng.normal(0, np.sqrt(2.0 / n), (m, n)).astype(np.float32) for n, m in zip(sizes, sizes[1:])]
        self.biases = [np.zeros(m, np.float32) for m in sizes[1:]]
        self.moments = [(np.zeros_like(p), np.zeros_like(p)) for p in self.weights + self.biases]
        self.t = 0

    def copy(self) -> "Mlp":
        other = Mlp.__new__(Mlp)
        other.weights = [w.copy() for w in self.weights]
        other.biases = [b.copy() for b in self.biases]
        return other

    def forward(self, x: np.ndarray) -> np.ndarray:
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if k < len(self.weights) - 1:
                x = np.maximum(x, 0)
        return x

    def step(self, x: np.ndarray, actions: np.ndarray, targets: np.ndarray, lr: float) -> None:
        """One Adam step on the Huber loss of Q(x, actions) against targets."""
        layers = [x]
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            z = layers[-1] @ w.T + b
            layers.append(np.maximum(z, 0) if k < len(self.weights) - 1 else z)
        q = layers[-1]
        error = q[np.arange(len(actions)), actions] - targets
        grad = np.zeros_like(q)
        grad[np.arange(len(actions)), actions] = np.clip(error, -1, 1) / len(actions)
        grads_w, grads_b = [], []
        for k in reversed(range(len(self.weights))):
            grads_w.append(grad.T @ layers[k])
            grads_b.append(grad.sum(0))
            if k > 0:
                grad = (grad @ self.weights[k]) * (layers[k] > 0)
        grads = list(reversed(grads_w)) + list(reversed(grads_b))
        self.t += 1
        for p, g, (m, v) in zip(self.weights + self.biases, grads, self.moments):
            m *= 0.9
            m += 0.1 * g
            v *= 0.999
            v += 0.001 * g * g
            p -= lr * (m / (1 - 0.9**self.t)) / (np.sqrt(v / (1 - 0.999**self.t)) + 1e-8)


def to_onnx(net: Mlp, input_shape: List[int], path: str) -> None:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, initializers = [], []
    previous = "observation"
    for k, (w, b) in enumerate(zip(net.weights, net.biases), start=1):
        initializers += [numpy_helper.from_array(w, f"fc{k}.weight"), numpy_helper.from_array(b, f"fc{k}.bias")]
        nodes.append(helper.make_node("Gemm", [previous, f"fc{k}.weight", f"fc{k}.bias"], [f"fc{k}"], transB=1))
        previous = f"fc{k}"
        if k < len(net.weights):
            nodes.append(helper.make_node("Relu", [previous], [f"relu{k}"]))
            previous = f"relu{k}"
    graph = helper.make_graph(
        nodes,
        "dqn",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, input_shape)],
        [helper.make_tensor_value_info(previous, TensorProto.FLOAT, [1, net.weights[-1].shape[0]])],
        initializers,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="navfi train_dqn.py")
    onnx.checker.check_model(model)
    onnx.save(model, path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("task", choices=sorted(TASKS))
    parser.add_argument("--steps", type=int, help="environment steps of training (default: the task's)")
    parser.add_argument("--output", help="the ONNX file (default: the task's)")
    args = parser.parse_args()
    task = TASKS[args.task]
    steps = args.steps or task["steps"]
    settings = task["settings"]
    env = gym_campaign.make_env(settings)
    sample, _ = env.reset(seed=task["seed"])
    # The input size follows from the declared preprocessing (a transpose keeps it).
    probe = gym_campaign.preprocessor(settings, env.observation_space, [1, _flat_size(env)])
    inputs = probe(sample).size
    actions = int(env.action_space.n)
    rng = np.random.default_rng(task["seed"])
    net = Mlp([inputs, task["hidden"], task["hidden"], actions], rng)
    target = net.copy()
    capacity = task["replay"]
    states = np.zeros((capacity, inputs), np.float32)
    next_states = np.zeros((capacity, inputs), np.float32)
    taken = np.zeros(capacity, np.int64)
    rewards = np.zeros(capacity, np.float32)
    ends = np.zeros(capacity, np.float32)
    start, end, decay = task["epsilon"]
    started = time.monotonic()
    observation, _ = env.reset(seed=task["seed"])
    x = probe(observation)
    episode, episode_return, returns = 0, 0.0, []
    for t in range(steps):
        epsilon = max(end, start - (start - end) * t / decay)
        action = int(rng.integers(actions)) if rng.random() < epsilon else int(np.argmax(net.forward(x[None])[0]))
        observation, reward, terminated, truncated, info = env.step(action)
        x_next = probe(observation)
        slot = t % capacity
        states[slot], next_states[slot], taken[slot], rewards[slot], ends[slot] = x, x_next, action, reward, float(terminated)
        episode_return += float(reward)
        x = x_next
        if terminated or truncated:
            returns.append(episode_return)
            episode += 1
            episode_return = 0.0
            observation, _ = env.reset(seed=task["seed"] + episode)
            x = probe(observation)
        if t >= task["learning_starts"] and t % task["learn_every"] == 0:
            batch = rng.integers(min(t + 1, capacity), size=task["batch"])
            # Double DQN: the online network chooses, the target network values.
            best = np.argmax(net.forward(next_states[batch]), axis=1)
            values = target.forward(next_states[batch])[np.arange(len(batch)), best]
            targets = rewards[batch] + task["gamma"] * (1 - ends[batch]) * values
            net.step(states[batch], taken[batch], targets.astype(np.float32), task["learning_rate"])
        if t % task["target_sync"] == 0:
            target = net.copy()
        if t % 10_000 == 0 and returns:
            print(f"step {t}: epsilon {epsilon:.2f}, mean return of the last 50 episodes {np.mean(returns[-50:]):.3f}", file=sys.stderr)
    seconds = time.monotonic() - started
    # The greedy policy on 100 episodes with seeds apart from training's.
    successes = 0
    for k in range(100):
        observation, info = env.reset(seed=10**6 + k)
        total, terminated, truncated = 0.0, False, False
        while not (terminated or truncated):
            action = int(np.argmax(net.forward(probe(observation)[None])[0]))
            observation, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
        successes += bool(task["success"](total, info, terminated))
    output = args.output or task["output"]
    to_onnx(net, [1, inputs], output)
    print(json.dumps({"task": args.task, "env": settings["id"], "steps": steps, "seed": task["seed"], "seconds": round(seconds, 1), "episodes": episode, "greedy_success_of_100": successes, "output": output}))
    return 0


def _flat_size(env: Any) -> int:
    return int(np.prod(env.observation_space.shape))


if __name__ == "__main__":
    sys.exit(main())
