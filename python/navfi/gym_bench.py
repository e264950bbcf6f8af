"""``python -m navfi bench gym``: environment steps a second of a Gymnasium campaign.

Three loops over the same environment, model and preprocessing, in one run: a plain Python
loop with onnxruntime and no faults (the peer: what a researcher writes by hand), navfi's
campaign loop fault-free, and navfi's at BER 1e-3 transient-M flips in the weights, each
navfi loop on 1 and on N worker processes. Each figure is the median of ``rounds`` rounds,
with its range. navfi's loops are whole campaign runs into a fresh store (claims, records,
commits included); their steps are the stored trials' steps.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List

import numpy as np

from . import gym_campaign

# From the repository's root, as the README's commands run.
DEFAULT_CAMPAIGN = os.path.join("campaigns", "gym-minigrid-doorkey.toml")


def _plain_loop(description: Dict[str, Any], model: str, episodes: int) -> float:
    """Steps a second of a hand-written loop: onnxruntime, the same preprocessing, argmax."""
    import onnxruntime

    settings = description["settings"]
    env = gym_campaign.make_env(settings)
    prepare = gym_campaign.preprocessor(settings, env.observation_space, description["input_shape"])
    session = onnxruntime.InferenceSession(model, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    shape = description["input_shape"]
    steps, start = 0, time.perf_counter()
    for k in range(episodes):
        observation, _ = env.reset(seed=k)
        for _ in range(settings["step_cap"]):
            q = session.run(None, {name: prepare(observation).reshape(shape)})[0]
            observation, _, terminated, truncated, _ = env.step(int(np.argmax(q)))
            steps += 1
            if terminated or truncated:
                break
    return steps / (time.perf_counter() - start)


def _campaign_text(campaign: str, model: str, sweep: str, repetitions: int) -> str:
    """The campaign file's [system] with an absolute model path, one sweep, no mitigations."""
    text = open(campaign).read()
    system = text[text.index("[system]") : text.index("[evaluation]")]
    lines = [line for line in system.splitlines() if not line.startswith("policy")]
    return (
        f"[campaign]\nname = \"bench-gym\"\nseed = 1\nrepetitions = {repetitions}\n\n"
        + "\n".join(lines)
        + f"\npolicy = {json.dumps(model)}\n\n[evaluation]\nstage = \"inference\"\n\n{sweep}\n"
    )


def _navfi_loop(text: str, workers: int, folder: str) -> float:
    path = os.path.join(folder, f"bench-{time.monotonic_ns()}.toml")
    with open(path, "w") as out:
        out.write(text)
    store = path.replace(".toml", ".sqlite")
    start = time.perf_counter()
    gym_campaign.run(path, store=store, workers=workers, progress=False)
    seconds = time.perf_counter() - start
    from . import Store

    steps = sum(int(row["steps"]) for row in Store(store).trials(frame=False))
    return steps / seconds


def bench(campaign: str = DEFAULT_CAMPAIGN, workers: int = 2, rounds: int = 3, repetitions: int = 200) -> List[Dict[str, Any]]:
    description = gym_campaign.describe(campaign)
    model = os.path.normpath(os.path.join(os.path.dirname(campaign), description["settings"]["policy"]))
    episodes = repetitions * description["settings"]["episodes"]
    fault_free = '[[sweep]]\nmodel = "none"'
    faulty = '[[sweep]]\nmodel = "flip"\nber = 0.001\nmode = "transient-m"\nsite = "*.weight|*.bias"'
    rows: Dict[str, List[float]] = {}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(rounds):
            rows.setdefault("onnxruntime loop, no faults, 1 process", []).append(_plain_loop(description, model, episodes))
            for n in sorted({1, workers}):
                for name, sweep in (("fault-free", fault_free), ("BER 1e-3 in the weights", faulty)):
                    text = _campaign_text(campaign, model, sweep, repetitions)
                    label = f"navfi, {name}, {n} worker{'s' if n > 1 else ''}"
                    rows.setdefault(label, []).append(_navfi_loop(text, n, folder))
    return [
        {"loop": label, "median": statistics.median(values), "low": min(values), "high": max(values), "rounds": len(values)}
        for label, values in rows.items()
    ]


def main(args: Any) -> int:
    results = bench(args.campaign, args.workers, args.rounds, args.repetitions)
    print(f"environment steps a second, {args.campaign}, {args.repetitions} trials a loop, median of {args.rounds} rounds [range]")
    for row in results:
        print(f"  {row['loop']:<48} {row['median']:>10.0f}  [{row['low']:.0f}, {row['high']:.0f}]")
    return 0
