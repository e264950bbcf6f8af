"""Gymnasium environments over navfi's simulators (the same transitions and rewards as the
Rust agents): ``navfi/GridWorld-v0`` and ``navfi/Drone-v0``, registered on import."""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _navfi


class GridWorldEnv(gym.Env):
    """Grid World (Sec. 3 of the paper): the agent starts at S, +1 for entering G, -1 for a
    hell cell H (both end the episode), 0 otherwise; moving off the grid stays put.

    Observation: the state, ``row * cols + col`` (Discrete). Actions: 0 up, 1 down, 2 left,
    3 right. ``map``: a shipped map (low, middle, high: 5 x 5; low10, middle10, high10: 10 x 10), a map's text or a file. An episode
    is truncated after ``max_steps`` steps (default: the Rust agents' evaluation cap, twice
    the cells). ``info``: ``outcome`` (goal, hell, continue) and ``position`` (row, col).
    ``render_mode="ansi"``: ``render()`` returns the map, the agent's cell as ``A``, and a
    line with the state and the steps taken.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, map: str = "middle", max_steps: Optional[int] = None, render_mode: Optional[str] = None):
        self.core = _navfi.GridWorldCore(map)
        self.rows, self.cols = self.core.shape
        self.max_steps = int(max_steps) if max_steps is not None else self.core.eval_cap
        if self.max_steps < 1:
            raise ValueError(f"max_steps {max_steps}: must be at least 1")
        self.observation_space = spaces.Discrete(self.core.states)
        self.action_space = spaces.Discrete(4)
        self.render_mode = render_mode
        self.state = self.core.start
        self.steps = 0

    def _info(self, outcome: str) -> Dict[str, Any]:
        return {"outcome": outcome, "position": divmod(self.state, self.cols)}

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None) -> Tuple[int, Dict[str, Any]]:
        super().reset(seed=seed)
        self.state = self.core.start
        self.steps = 0
        return self.state, self._info("continue")

    def step(self, action: int) -> Tuple[int, float, bool, bool, Dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r}: give 0 to 3")
        next_state, reward, done, outcome = self.core.step(self.state, int(action))
        self.state = int(next_state)
        self.steps += 1
        truncated = not done and self.steps >= self.max_steps
        return self.state, float(reward), bool(done), truncated, self._info(outcome)

    def render(self) -> Optional[str]:
        if self.render_mode != "ansi":
            return None
        row, col = divmod(self.state, self.cols)
        # The map as the shipped map files write it (free cells "."), the agent's cell as A.
        lines = [
            "".join("A" if (r, c) == (row, col) else letter.replace("F", ".") for c, letter in enumerate(line))
            for r, line in enumerate(self.core.rows)
        ]
        lines.append(f"state {self.state} (row {row}, col {col}) after {self.steps} step{'' if self.steps == 1 else 's'}")
        return "\n".join(lines) + "\n"


class DroneEnv(gym.Env):
    """The drone in a 3D indoor map (``long`` or ``vanleer``), as navfi's flights see it.

    Observation: the camera's 103 x 103 RGB frame (uint8, height x width x channel); with
    ``observation="policy"``, the drone policy's input instead (3 x 103 x 103 float32,
    channel major, standardised per image: what navfi's flights feed C3F2, and what
    ``navfi.Policy.preprocess`` makes of a frame). ``render()`` gives the frame either way.
    Actions: 25, a 5 x 5 grid of yaw change and climb over the reduced field of view, with
    the simulator's action noise. Reward: the depth-window obstacle measure, in (0, 1], or
    -1 on a collision or when the measure falls below 0.07. The episode terminates on a
    collision (the paper's evaluation: "stop only on collision"; with
    ``stop_on_crash=True``, also on the crash rule, as in training) and is truncated after
    ``max_steps`` (default 500, navfi's flight cap). ``info``: ``distance`` (horizontal
    metres this flight), ``mean_safe_flight`` (mean distance of this environment's flights
    since the last seeded reset, the current one included), ``collided``, ``crashed``, ``pose``, ``spawn``.
    ``reset(options={"spawn": k})`` picks the spawn point; otherwise it is drawn.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        map: str = "long",
        max_steps: int = 500,
        stop_on_crash: bool = False,
        render_mode: Optional[str] = None,
        observation: str = "frame",
    ):
        self.core = _navfi.DroneCore(map)
        if max_steps < 1:
            raise ValueError(f"max_steps {max_steps}: must be at least 1")
        if observation not in ("frame", "policy"):
            raise ValueError(f"observation {observation!r}: give 'frame' (uint8 pixels) or 'policy' (the policy's input)")
        self.observation = observation
        self.max_steps = int(max_steps)
        self.stop_on_crash = bool(stop_on_crash)
        self.render_mode = render_mode
        if observation == "policy":
            # Standardised over n values, no value lies further than sqrt(n - 1) from 0.
            bound = float(np.sqrt(3 * 103 * 103))
            self.observation_space = spaces.Box(-bound, bound, shape=(3, 103, 103), dtype=np.float32)
        else:
            self.observation_space = spaces.Box(0, 255, shape=(103, 103, 3), dtype=np.uint8)
        self.action_space = spaces.Discrete(25)
        self.frame = np.zeros((103, 103, 3), dtype=np.uint8)
        self.steps = 0
        self.distance = 0.0
        self.spawn = 0
        self.finished: list = []

    def _info(self, collided: bool = False, crashed: bool = False) -> Dict[str, Any]:
        flights = self.finished + [self.distance]
        return {
            "distance": self.distance,
            "mean_safe_flight": float(np.mean(flights)),
            "collided": collided,
            "crashed": crashed,
            "pose": self.core.pose,
            "spawn": self.spawn,
        }

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            # A seeded reset starts a new series of flights (and makes it reproducible).
            self.finished = []
        elif self.steps > 0:
            self.finished.append(self.distance)
        spawns = self.core.spawns
        if options and "spawn" in options:
            self.spawn = int(options["spawn"])
        else:
            self.spawn = int(self.np_random.integers(spawns))
        noise_seed = int(self.np_random.integers(2**63))
        self.frame = self.core.reset(noise_seed, self.spawn)
        self.steps = 0
        self.distance = 0.0
        return self._observe(), self._info()

    def _observe(self) -> np.ndarray:
        if self.observation == "policy":
            return _navfi.drone_observation(self.frame).reshape(3, 103, 103)
        return self.frame

    def step(self, action: int) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r}: give 0 to 24")
        frame, reward, collided, crashed, distance = self.core.step(int(action))
        self.frame = frame
        self.steps += 1
        self.distance += float(distance)
        terminated = bool(collided or (crashed and self.stop_on_crash))
        truncated = not terminated and self.steps >= self.max_steps
        info = self._info(bool(collided), bool(crashed))
        if terminated or truncated:
            self.finished.append(self.distance)
            self.steps = 0
            info["mean_safe_flight"] = float(np.mean(self.finished))
        return self._observe(), float(reward), terminated, truncated, info

    def render(self) -> Optional[np.ndarray]:
        return self.frame if self.render_mode == "rgb_array" else None


def register() -> None:
    """Registers ``navfi/GridWorld-v0`` and ``navfi/Drone-v0`` with gymnasium (once)."""
    for name, entry in (("navfi/GridWorld-v0", GridWorldEnv), ("navfi/Drone-v0", DroneEnv)):
        if name not in gym.registry:
            gym.register(id=name, entry_point=entry)
