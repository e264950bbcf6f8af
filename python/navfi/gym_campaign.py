"""Fault campaigns on any Gymnasium environment: ``python -m navfi run FILE``.

A campaign file with ``[system] env = "gymnasium"`` names a registered environment id, a
user's ONNX policy and the rules that join them (see navfi_lab's ``campaign::gymnasium``).
navfi (Rust) keeps everything that decides a record: the policy's network and its faults
(the same fault draws as every navfi campaign), the episodes' reset seeds, the success
rule, the golden comparison, the store. This module only builds the environment, turns
each observation into the model's input as the file declares, and turns each decision
into an action.

Workers are processes (the GIL would serialise threads): each is a run of its own on the
same store, sharing its trials through the store's claims, so any number of workers, a
kill -9 and a resume, or shards merged later all give the same store.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from . import _navfi


class CampaignError(ValueError):
    """A campaign the environment cannot honour (exit 2 from the command line)."""


def describe(path: str, repetitions: Optional[int] = None) -> Dict[str, Any]:
    """The Gymnasium campaign at ``path``: name, digest, points, settings, model shape."""
    return json.loads(_navfi.gymnasium_campaign(path, repetitions))


def _import(name: str, what: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError as error:
        raise CampaignError(f"{what}: cannot import `{name}` ({error}); install the package that provides it") from None


def make_env(settings: Dict[str, Any]) -> Any:
    """The campaign's environment: ``module`` imported, ``gymnasium.make(id, **kwargs)``,
    then each wrapper in order. Each failure is a one-line CampaignError naming the key."""
    gymnasium = _import("gymnasium", "system.env = \"gymnasium\"")
    if settings.get("module"):
        _import(settings["module"], "system.module")
    env_id = settings["id"]
    try:
        spec = gymnasium.spec(env_id)
    except Exception as error:  # gymnasium raises its own NameNotFound / VersionNotFound
        hint = "" if settings.get("module") else " (give system.module to import the package that registers it)"
        raise CampaignError(f"system.id: `{env_id}` is not a registered Gymnasium environment{hint}: {error}") from None
    try:
        env = gymnasium.make(spec, **settings.get("kwargs", {}))
    except Exception as error:
        raise CampaignError(f"system.kwargs: gymnasium.make(`{env_id}`) refused them: {type(error).__name__}: {error}") from None
    for wrapper in settings.get("wrappers", []):
        module_name, _, attribute = wrapper.partition(":")
        module = _import(module_name, f"system.wrappers: `{wrapper}`")
        target: Any = module
        for part in attribute.split("."):
            target = getattr(target, part, None)
            if target is None:
                raise CampaignError(f"system.wrappers: `{wrapper}`: `{module_name}` has no `{attribute}`")
        try:
            env = target(env)
        except Exception as error:
            raise CampaignError(f"system.wrappers: `{wrapper}` refused the environment: {type(error).__name__}: {error}") from None
    return env


def _prod(shape: Any) -> int:
    return int(math.prod(int(n) for n in shape))


def preprocessor(settings: Dict[str, Any], space: Any, input_shape: List[int]) -> Callable[[Any], np.ndarray]:
    """The declared observation preprocessing for ``space`` as a function of one
    observation, checked against the model's input: a CampaignError names any mismatch."""
    from gymnasium import spaces

    spec = settings["observation"]
    key = spec.get("key")
    if key is not None:
        if not isinstance(space, spaces.Dict) or key not in space.spaces:
            keys = list(space.spaces) if isinstance(space, spaces.Dict) else None
            raise CampaignError(
                f"system.observation.key: `{key}` is not a key of the observation space ({keys if keys is not None else type(space).__name__})"
            )
        space = space.spaces[key]
    elif isinstance(space, spaces.Dict):
        raise CampaignError(
            f"system.observation: the observations are a Dict ({', '.join(space.spaces)}): give observation = {{ key = \"...\" }}"
        )
    wanted = _prod(input_shape)
    one_hot = bool(spec.get("one_hot"))
    if isinstance(space, spaces.Discrete):
        n, start = int(space.n), int(space.start)
        size = n if one_hot else 1
        if size != wanted:
            fix = "" if one_hot else f" (observation = {{ one_hot = true }} feeds {n} values)"
            raise CampaignError(
                f"system.observation: a Discrete({n}) observation gives {size} value(s); the policy's input {input_shape} takes {wanted}{fix}"
            )
        if one_hot:
            eye = np.eye(n, dtype=np.float32)
            return lambda obs: eye[int(obs) - start]
        scale = np.float32(spec.get("scale", 1.0))
        return lambda obs: np.array([np.float32(int(obs)) * scale], dtype=np.float32)
    if one_hot:
        raise CampaignError(f"system.observation.one_hot: only a Discrete observation is an index; this one is {type(space).__name__}")
    if not isinstance(space, (spaces.Box, spaces.MultiBinary, spaces.MultiDiscrete)):
        raise CampaignError(
            f"system.observation: a {type(space).__name__} observation is not one navfi can feed a network (Discrete, Box, MultiBinary, MultiDiscrete, or a Dict by key)"
        )
    shape = tuple(int(n) for n in space.shape)
    transpose = bool(spec.get("transpose_hwc_to_chw"))
    if transpose:
        if len(shape) != 3:
            raise CampaignError(f"system.observation.transpose: hwc-chw moves an image's channels first; this observation's shape is {shape}")
        shape = (shape[2], shape[0], shape[1])
    if _prod(shape) != wanted:
        raise CampaignError(
            f"system.observation: the observation's shape {shape} gives {_prod(shape)} values; the policy's input {input_shape} takes {wanted}: declare its preprocessing (key, transpose) or give the model that fits"
        )

    def per_channel(name: str, values: List[float]) -> Optional[np.ndarray]:
        if not values:
            return None
        array = np.asarray(values, dtype=np.float32)
        if len(values) == 1:
            return array[0]
        channels = shape[0]
        if len(values) != channels:
            raise CampaignError(
                f"system.observation.{name}: one value, or one a channel ({channels} along the first axis of {shape}); not {len(values)}"
            )
        return array.reshape((channels,) + (1,) * (len(shape) - 1))

    mean = per_channel("mean", spec.get("mean", []))
    std = per_channel("std", spec.get("std", []))
    scale = np.float32(spec.get("scale", 1.0))

    def prepare(obs: Any) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if transpose:
            x = np.transpose(x, (2, 0, 1))
        if scale != 1.0:
            x = x * scale
        if mean is not None:
            x = x - mean
        if std is not None:
            x = x / std
        return np.ascontiguousarray(x, dtype=np.float32).reshape(-1)

    return prepare


def actor(settings: Dict[str, Any], space: Any, outputs: int) -> Tuple[bool, Callable[[Any], Any]]:
    """How a decision becomes the environment's action: (argmax?, convert). ``convert``
    takes the argmax index (or the outputs, under clip). A CampaignError names a mismatch."""
    from gymnasium import spaces

    if settings["action"] == "argmax":
        if not isinstance(space, spaces.Discrete):
            raise CampaignError(
                f"system.action: argmax chooses a Discrete action, and the action space is {space} (a Box: action = \"clip\"; MultiDiscrete and others are not supported)"
            )
        n, start = int(space.n), int(space.start)
        mapping = settings.get("action_map") or list(range(outputs))
        if outputs != n and not settings.get("action_map"):
            raise CampaignError(
                f"system.action: the model has {outputs} outputs and the action space Discrete({n}) has {n} actions (action_map maps outputs to actions)"
            )
        if any(a >= n for a in mapping):
            raise CampaignError(f"system.action_map: {mapping} names an action past Discrete({n})")
        return True, lambda index: start + mapping[index]
    if not isinstance(space, spaces.Box):
        raise CampaignError(f"system.action: clip takes a Box action space, and this one is {space} (a Discrete one: action = \"argmax\")")
    shape = tuple(int(n) for n in space.shape)
    if _prod(shape) != outputs:
        raise CampaignError(f"system.action: the model's {outputs} outputs do not fill the Box action of shape {shape}")
    low, high, dtype = space.low, space.high, space.dtype
    return False, lambda values: np.clip(np.asarray(values).reshape(shape), low, high).astype(dtype)


def _number(key: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CampaignError(f"system.metrics: info key `{key}` holds {value!r}, not a number") from None
    return number


def stepper(description: Dict[str, Any]) -> Tuple[Any, Callable[[Any], None]]:
    """The campaign's environment and its ``step_trial(trial)``, checked against the model
    before the first trial."""
    settings = description["settings"]
    env = make_env(settings)
    prepare = preprocessor(settings, env.observation_space, description["input_shape"])
    argmax, to_action = actor(settings, env.action_space, description["outputs"])
    keys = [settings["success"][len("not "):] if settings["success"].startswith("not ") else settings["success"]]
    info_keys = [k[len("info:"):] for k in keys if k.startswith("info:")] + list(settings.get("metrics", []))

    def step_trial(trial: Any) -> None:
        for _ in range(trial.episodes):
            seed = trial.start_episode()
            observation, info = env.reset(seed=int(seed))
            total, terminated, truncated = 0.0, False, False
            for _ in range(trial.step_cap):
                x = prepare(observation)
                action = to_action(trial.act(x) if argmax else trial.outputs(x))
                observation, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                if terminated or truncated:
                    break
            values = {k: _number(k, info[k]) for k in info_keys if k in info}
            trial.end_episode(total, bool(terminated), bool(truncated), values)

    return env, step_trial


def check(path: str, repetitions: Optional[int] = None) -> Dict[str, Any]:
    """Loads the campaign and builds its environment once, so that every refusal comes
    before a store is opened or a worker started."""
    description = describe(path, repetitions)
    env, _ = stepper(description)
    env.close()
    return description


def run_worker(path: str, store: str, repetitions: Optional[int], shard: Optional[str], stop_after: Optional[int], progress: bool) -> Tuple[int, int, float, bool]:
    """One worker: the environment, then navfi's runner over the store's unclaimed trials."""
    description = describe(path, repetitions)
    env, step_trial = stepper(description)
    try:
        return _navfi.run_gymnasium(path, store, step_trial, repetitions, shard, stop_after, progress)
    finally:
        env.close()


def run(
    path: str,
    store: Optional[str] = None,
    workers: int = 1,
    repetitions: Optional[int] = None,
    shard: Optional[str] = None,
    report: Optional[str] = None,
    progress: bool = True,
    stop_after: Optional[int] = None,
) -> Dict[str, Any]:
    """Runs (or resumes) the Gymnasium campaign at ``path`` into ``store`` (default: the
    file's name with .sqlite, here) on ``workers`` processes; writes the report into
    ``report`` when given. Returns what ran."""
    if workers < 1:
        raise CampaignError(f"--workers {workers}: must be at least 1")
    description = check(path, repetitions)
    if store is None:
        store = os.path.splitext(os.path.basename(path))[0] + ".sqlite"
    start = time.monotonic()
    if workers == 1:
        ran, skipped, _, stopped = run_worker(path, store, repetitions, shard, stop_after, progress)
    else:
        command = [sys.executable, "-m", "navfi", "_worker", path, "--store", store]
        if repetitions is not None:
            command += ["--repetitions", str(repetitions)]
        if shard is not None:
            command += ["--shard", shard]
        if stop_after is not None:
            command += ["--stop-after", str(stop_after)]
        # Only the first worker writes progress lines; the store says the rest.
        processes = [
            subprocess.Popen(command + ([] if k == 0 and progress else ["--quiet"]), stdout=subprocess.PIPE, text=True)
            for k in range(workers)
        ]
        results = []
        failed = []
        for process in processes:
            out, _ = process.communicate()
            if process.returncode != 0:
                failed.append(process.returncode)
                continue
            results.append(json.loads(out.strip().splitlines()[-1]))
        if failed:
            raise OSError(f"{len(failed)} of {workers} workers failed (exit {failed}); the store keeps every finished trial: run again to resume")
        ran = sum(r["ran"] for r in results)
        skipped = min(r["skipped"] for r in results)
        stopped = any(r["stopped"] for r in results)
    seconds = time.monotonic() - start
    summary = {"campaign": description["name"], "ran": ran, "skipped": skipped, "seconds": seconds, "stopped": stopped, "store": store, "workers": workers}
    if report is not None:
        summary["report"] = _navfi.report(store, report)
    return summary
