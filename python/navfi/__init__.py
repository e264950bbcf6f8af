"""navfi: hardware fault injection for learning-based navigation, from Python.

Exact number formats (fixed point Q(s,i,f) in two's complement or sign-magnitude, fp32,
fp16, bf16), exact fault models (bit flips, stuck-at-0/1, at a bit error rate or an exact
count, into named sites), navfi's crash-safe
campaigns and their SQLite stores, and Gymnasium environments (``navfi/GridWorld-v0``,
``navfi/Drone-v0``, registered on import when gymnasium is installed). Everything runs
through the same Rust code as the ``navfi`` command line, so a fault here is bit for bit the
fault there.

Flip bits in a numpy array::

    import numpy as np, navfi
    weights = np.random.default_rng(0).uniform(-1, 1, 1000).astype(np.float32)
    faults = navfi.inject(weights, "flip:ber=1e-3", format="q1.4.11", seed=7)
    print(len(faults), faults.rows()[0])
    faults.undo(weights)            # the faulted entries get their values back

Errors raise ``ValueError`` (bad input: a format, a spec, a campaign file) or ``OSError``
(the machine), with navfi's message.
"""

from __future__ import annotations

import json
import warnings
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _navfi
from ._navfi import Buffer, FaultSpec, Format

__all__ = [
    "Buffer",
    "FaultList",
    "FaultSpec",
    "Format",
    "Store",
    "encode",
    "decode",
    "round",
    "inject",
    "plan",
    "run",
    "report",
    "__version__",
]

__version__: str = _navfi.__version__

FormatLike = Union[str, Format]
SpecLike = Union[str, FaultSpec]
Arrays = Union[np.ndarray, Mapping[str, np.ndarray]]


def _format(format: FormatLike) -> Format:
    return format if isinstance(format, Format) else Format(str(format))


def _spec(spec: SpecLike) -> FaultSpec:
    return spec if isinstance(spec, FaultSpec) else FaultSpec(str(spec))


def _flat32(values: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32).reshape(-1))


def encode(values: Any, format: FormatLike) -> np.ndarray:
    """The words (uint32, same shape) of ``values`` in ``format``, rounded to nearest: fixed
    point saturates at its range ends and stores NaN as 0, floats follow IEEE. The same words
    as ``navfi bits``."""
    array = np.asarray(values, dtype=np.float32)
    return _format(format).encode(_flat32(array)).reshape(array.shape)


def decode(words: Any, format: FormatLike) -> np.ndarray:
    """The values (float32, same shape) of ``words`` in ``format``; bits above its width are
    ignored."""
    array = np.asarray(words, dtype=np.uint32)
    flat = np.ascontiguousarray(array.reshape(-1))
    return _format(format).decode(flat).reshape(array.shape)


def round(values: Any, format: FormatLike) -> np.ndarray:  # noqa: A001 - numpy's name
    """``values`` rounded to the nearest value ``format`` holds (float32, same shape)."""
    return decode(encode(values, format), format)


def _writable(name: str, array: np.ndarray) -> np.ndarray:
    if not isinstance(array, np.ndarray):
        raise ValueError(f"site {name}: a numpy array is needed to inject in place, not {type(array).__name__}")
    if not np.issubdtype(array.dtype, np.floating):
        raise ValueError(f"site {name}: a float array is needed, not {array.dtype}")
    if not array.flags.writeable:
        raise ValueError(f"site {name}: the array is read-only")
    return array


def _apply(writes: Iterable[Any], arrays: Mapping[str, np.ndarray]) -> None:
    for site, indices, values in writes:
        target = arrays[site]
        flat = target.reshape(-1)
        if not np.shares_memory(flat, target):
            raise ValueError(f"site {site}: the array is not contiguous, so it cannot be written in place")
        flat[indices.astype(np.intp)] = values


class FaultList:
    """The faults an injection applied, in order: ``rows()`` (site, index, bit, model,
    persistence, before, after words and their values), ``undo`` and ``replay`` on the
    arrays or buffers they were applied to, ``to_pandas()`` where pandas is installed."""

    def __init__(self, core: "_navfi.FaultList"):
        self._core = core

    def __len__(self) -> int:
        return len(self._core)

    def __repr__(self) -> str:
        return f"FaultList({len(self)} faults)"

    def rows(self) -> List[Dict[str, Any]]:
        """One dict a fault, in the order applied."""
        return self._core.rows()

    def to_pandas(self) -> Any:
        """The rows as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.rows(), columns=["site", "index", "bit", "model", "persistence", "before", "after", "value_before", "value_after"])

    def undo(self, target: Union[Arrays, Buffer, Sequence[Buffer]]) -> None:
        """Restores what the faults changed: in arrays (the ones injected, by the same names)
        every faulted entry gets its value from before; in buffers the memory faults are
        undone (stuck bits end with ``Buffer.clear_stuck``)."""
        buffers = _buffers(target)
        if buffers is not None:
            self._core.undo(buffers)
        else:
            _apply(self._core.undo_writes(), _sites(target))

    def replay(self, target: Union[Arrays, Buffer, Sequence[Buffer]]) -> None:
        """Applies the same faults again (to fresh copies, say)."""
        buffers = _buffers(target)
        if buffers is not None:
            self._core.replay(buffers)
        else:
            _apply(self._core.replay_writes(), _sites(target))


def _buffers(target: Any) -> Optional[List[Buffer]]:
    if isinstance(target, Buffer):
        return [target]
    if isinstance(target, (list, tuple)) and target and all(isinstance(b, Buffer) for b in target):
        return list(target)
    return None


def _sites(target: Arrays) -> Dict[str, np.ndarray]:
    if isinstance(target, np.ndarray):
        return {"array": _writable("array", target)}
    if isinstance(target, Mapping):
        return {str(name): _writable(str(name), array) for name, array in target.items()}
    raise ValueError("give a numpy array, a dict of named arrays, a Buffer or a list of Buffers")


def _check_representable(sites: Mapping[str, np.ndarray], fmt: Format, unrepresentable: str) -> None:
    """Says (a warning, or ValueError for ``"raise"``) which values ``fmt`` cannot hold and
    what their words become: fixed point saturates at its range ends and stores NaN as 0; a
    float format rounds past its range to infinity (NaN it holds)."""
    if unrepresentable not in ("warn", "raise", "ignore"):
        raise ValueError(f"unrepresentable={unrepresentable!r}: give 'warn', 'raise' or 'ignore'")
    if unrepresentable == "ignore":
        return
    fixed = not any(name == "exponent" for name, _, _ in fmt.fields)
    for name, values in sites.items():
        # On the array as it is (no copy): NaN compares false, so it is never "outside".
        nan = int(np.count_nonzero(np.isnan(values))) if fixed else 0
        outside = int(np.count_nonzero(values > fmt.max)) + int(np.count_nonzero(values < fmt.min))
        if nan == 0 and outside == 0:
            continue
        parts = []
        if outside:
            becomes = "saturated to the nearest end" if fixed else "rounded to infinity"
            parts.append(f"{outside} values outside [{fmt.min}, {fmt.max}] {becomes}")
        if nan:
            parts.append(f"{nan} NaN values stored as 0 (fixed point has no NaN)")
        message = (
            f"site {name}: {' and '.join(parts)} in the words the faults strike "
            f"(the array keeps the values faults do not change); pass unrepresentable='ignore' to silence this"
        )
        if unrepresentable == "raise":
            raise ValueError(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def inject(
    target: Union[Arrays, Buffer, Sequence[Buffer]],
    spec: SpecLike,
    format: Optional[FormatLike] = None,
    seed: int = 0,
    unrepresentable: str = "warn",
) -> FaultList:
    """Injects ``spec`` (navfi's fault grammar, e.g. ``"flip:ber=1e-3:bits=sign|integer"``;
    ``navfi faults`` prints it)
    into ``target`` and returns what was applied.

    - A numpy array (site ``array``) or a dict of named arrays (a set of sites, so ``site=``
      patterns work), read as words of ``format`` (each value rounded to nearest, which
      must be given): the faulted entries are written in place, the others are left as
      they are. Permanent (stuck-at) faults change the words once; to keep them stuck
      across later writes, use a ``Buffer``. One-read faults are refused (an array has no
      reads to end them).
    - A ``Buffer`` or a list of them (their own formats): the injector's every model, stuck
      bits kept across ``Buffer.write``.

    Positions are drawn from seed ``seed`` (stream "faults"): the same seed, sites and spec
    give the same faults. A ``site=`` pattern that matches none of the sites is a
    ValueError listing them. Array values ``format`` cannot hold (NaN in fixed point, values
    past its range) are said in a RuntimeWarning naming the site, with what their words
    become; ``unrepresentable="raise"`` makes it a ValueError, ``"ignore"`` silences it.
    """
    spec = _spec(spec)
    if seed < 0:
        raise ValueError(f"seed {seed}: must be at least 0")
    buffers = _buffers(target)
    if buffers is not None:
        return FaultList(_navfi.inject_buffers(buffers, spec, seed))
    if format is None:
        raise ValueError("format: give the format the arrays' values are stored in (e.g. 'q1.4.11')")
    sites = _sites(target)
    fmt = _format(format)
    _check_representable(sites, fmt, unrepresentable)
    names = list(sites)
    flats = [_flat32(sites[name]) for name in names]
    core, writes = _navfi.inject_arrays(names, flats, fmt, spec, seed)
    _apply(writes, sites)
    return FaultList(core)


def plan(path: str, threads: Optional[int] = None, repetitions: Optional[int] = None) -> Dict[str, Any]:
    """The campaign's points, trials and estimated run time on ``threads`` threads (timed on
    a few of its trials, as ``navfi plan``): ``estimated_seconds`` is ``setup_seconds`` (what
    every trial shares, made once: an inference campaign's fault-free policy) plus
    ``seconds_per_trial`` times the trials over the threads. A Gymnasium campaign's trials
    step Python's environment and are not timed: ``estimated_seconds`` is None and
    ``run_with`` says what to type."""
    return json.loads(_navfi.plan(str(path), threads, repetitions))


def run(
    path: str,
    store: Optional[str] = None,
    threads: Optional[int] = None,
    progress: bool = True,
    repetitions: Optional[int] = None,
) -> Dict[str, Any]:
    """Runs (or resumes) the campaign file at ``path`` into ``store`` (default: the file's
    name with .sqlite, in the current folder), exactly as ``navfi run``: the same store and
    records. Releases the GIL while it runs. Returns trials run and already there, seconds,
    and whether it stopped early. A Gymnasium campaign is a ValueError pointing to
    ``python -m navfi run`` (``navfi.gym_campaign.run``), whose workers step it."""
    import os

    if store is None:
        store = os.path.splitext(os.path.basename(str(path)))[0] + ".sqlite"
    ran, skipped, seconds, stopped = _navfi.run(str(path), str(store), threads, progress, repetitions)
    return {"store": str(store), "ran": ran, "skipped": skipped, "seconds": seconds, "stopped": stopped}


def report(store: str, out_dir: str) -> str:
    """Writes the store's report (HTML, SVG figures, CSV) into ``out_dir``; returns the path
    of its index.html."""
    return _navfi.report(str(store), str(out_dir))


class Store:
    """A campaign store, opened to read: ``trials()`` (one row a trial, as ``navfi export``)
    and ``points()`` (one row a point: estimates with 95% intervals), as pandas DataFrames
    where pandas is installed, numpy structured arrays otherwise."""

    def __init__(self, path: str):
        self._core = _navfi.Store(str(path))
        self.path = str(path)

    def __len__(self) -> int:
        return len(self._core)

    def __repr__(self) -> str:
        campaign = self.campaign()
        trials = len(self)
        return f"<navfi.Store {self.path!r}: campaign {campaign.get('name')!r}, {trials} trial{'' if trials == 1 else 's'}>"

    def campaign(self) -> Dict[str, Any]:
        """The campaign the store was made from."""
        return json.loads(self._core.campaign_json())

    def trials(self, frame: Optional[bool] = None) -> Any:
        """The trials: point, repetition, seed, faults_applied, faults_digest, duration_us and
        every metric (success, success_rate, steps_to_goal, mean_reward, ...)."""
        rows = []
        for record in json.loads(self._core.trials_json()):
            metrics = record.pop("metrics")
            for key in ("reward_curve", "histogram", "bits"):
                metrics.pop(key, None)
            non_finite = metrics.pop("non_finite", {})
            record.update(metrics)
            record["non_finite_faults"] = sum(non_finite.values())
            rows.append(record)
        return _table(rows, frame)

    def points(self, frame: Optional[bool] = None) -> Any:
        """One row a point: its key, trials, and each estimate with its interval (columns
        ``NAME``, ``NAME_low``, ``NAME_high``; a Gymnasium campaign's declared info metrics
        as ``info:KEY``)."""
        rows = []
        for summary in json.loads(self._core.points_json()):
            row: Dict[str, Any] = {"point": summary["key"], "trials": summary["trials"]}
            # A Gymnasium campaign's info metrics are columns `info:KEY` (as the report's).
            named = list(summary.items()) + [(f"info:{k}", v) for k, v in summary.get("info", {}).items()]
            for name, value in named:
                if isinstance(value, dict) and {"estimate", "low", "high"} <= set(value):
                    row[name] = value["estimate"]
                    row[name + "_low"] = value["low"]
                    row[name + "_high"] = value["high"]
            rows.append(row)
        return _table(rows, frame)


def _table(rows: List[Dict[str, Any]], frame: Optional[bool]) -> Any:
    columns: List[str] = []
    for row in rows:
        columns.extend(key for key in row if key not in columns)
    if frame is None or frame:
        try:
            import pandas as pd

            return pd.DataFrame(rows, columns=columns)
        except ImportError:
            if frame:
                raise
    dtypes = []
    for column in columns:
        values = [row.get(column) for row in rows]
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            dtypes.append((column, "?"))
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present) and len(present) == len(values):
            # Seeds are unsigned 64-bit.
            dtypes.append((column, "u8" if min(present) >= 0 else "i8"))
        elif present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            dtypes.append((column, "f8"))
        else:
            dtypes.append((column, object))
    table = np.empty(len(rows), dtype=dtypes)
    for column, kind in dtypes:
        values = [row.get(column) for row in rows]
        if kind == "f8":
            values = [np.nan if v is None else v for v in values]
        elif kind == "?":
            values = [bool(v) for v in values]
        table[column] = values
    return table


try:  # Gymnasium environments, where gymnasium is installed.
    from . import envs as _envs

    _envs.register()
except ImportError:  # pragma: no cover - gymnasium is optional
    pass


class Policy:
    """A network navfi can run as a policy whose weights and inference buffers are fault
    sites: your own ONNX model (opset 13+, feed-forward: Gemm, MatMul, Add, Conv, Relu,
    LeakyRelu, Tanh, Sigmoid, MaxPool, AveragePool, Flatten, Reshape, Identity, Softmax; sites
    named as its initializers and node outputs, in the formats given), a policy file of
    ``navfi import``, or navfi's own C3F2 drone policy file (``models/drone-long.navfi``;
    sites named as in drone campaigns, in the file's formats).

    ``preprocess(obs)`` turns an environment's observation into the policy's input (Drone-v0's
    uint8 frames, Grid World's state index), ``q_values(x)`` runs one pass, ``act(x)`` is the
    greedy action, ``inject(spec, seed)`` faults the sites the spec's ``site=`` pattern
    matches (stuck bits stay forced pass after pass), ``undo()`` ends every fault. A user's
    own Gymnasium loop can drive it step by step::

        policy = navfi.Policy.load("models/drone-long.navfi")
        policy.inject("flip:ber=1e-4:site=*.weights", seed=1)
        action = policy.act(policy.preprocess(frame))
    """

    def __init__(self, core: "_navfi.Policy", path: str = "?"):
        self._core = core
        self.path = path

    def __repr__(self) -> str:
        sites = self.sites()
        parameters = [s for s in sites if s["kind"] == "parameter"]
        formats = sorted({s["format"] for s in parameters}) or ["-"]
        buffers = sorted({s["format"] for s in sites if s["kind"] != "parameter"}) or ["-"]
        return (
            f"<navfi.Policy {self.path!r}: input {self.input_shape}, {len(parameters)} parameter sites"
            f" ({sum(s['words'] for s in parameters)} words, {'/'.join(formats)}),"
            f" {len(sites) - len(parameters)} inference sites ({'/'.join(buffers)})>"
        )

    @classmethod
    def load(cls, path: str, weight_format: FormatLike = "q1.4.11", activation_format: FormatLike = "q1.7.8") -> "Policy":
        """Imports the ONNX model at ``path`` in the given formats (Q(1,7,8) activations can be
        too coarse for a policy whose Q-values differ by less than 1/256: try Q(1,4,11)), or
        reads a policy file navfi wrote (``navfi import``'s or a C3F2 drone policy's: its own
        formats, the arguments unused); ValueError naming what navfi cannot run."""
        return cls(_navfi.Policy.load(str(path), _format(weight_format), _format(activation_format)), str(path))

    def preprocess(self, observation: Any, columns: Optional[int] = None) -> np.ndarray:
        """The policy's input (float32, of ``input_shape``) for an environment's observation:

        - a Drone-v0 frame (103 x 103 x 3 uint8, height x width x channel): channel major,
          standardised per image, as navfi's flights feed C3F2 (the same values to the bit);
        - a Grid World state index (GridWorld-v0's, or FrozenLake's): one-hot, one input a
          cell, when the policy takes one input a cell; ``(row, col)`` when it takes 2 (give
          ``columns``, the map's width);
        - values already of the input's shape or size, as float32.

        Anything else is a ValueError saying what the policy takes."""
        shape = tuple(self.input_shape)
        size = int(np.prod(shape))
        array = np.asarray(observation)
        if array.dtype == np.uint8 and array.ndim == 3 and array.shape[-1] == 3:
            return _navfi.drone_observation(np.ascontiguousarray(array)).reshape(shape)
        if array.ndim == 0 and np.issubdtype(array.dtype, np.integer):
            state = int(array)
            if size == 2:
                if columns is None or columns < 1:
                    raise ValueError(f"state {state}: the policy takes (row, col); give columns=, the map's width")
                return np.array(divmod(state, int(columns)), dtype=np.float32).reshape(shape)
            if not 0 <= state < size:
                raise ValueError(f"state {state}: the policy's one-hot input has {size} cells")
            one_hot = np.zeros(size, dtype=np.float32)
            one_hot[state] = 1.0
            return one_hot.reshape(shape)
        if array.dtype != np.uint8 and array.size == size:
            return np.asarray(array, dtype=np.float32).reshape(shape)
        raise ValueError(
            f"an observation of shape {array.shape} ({array.dtype}): the policy takes {list(shape)} float32 "
            "(Drone-v0 frames and Grid World state indices are converted; other observations are yours to convert)"
        )

    def _input(self, observation: Any) -> np.ndarray:
        """``observation`` as the flat input, refusing what would run silently wrong: 8-bit
        pixels, or a shape that is not the input's (leading 1s aside)."""
        array = np.asarray(observation)
        if array.dtype == np.uint8:
            raise ValueError(
                f"an observation of uint8 values, shape {array.shape}: the policy takes {self.input_shape} float32; "
                "policy.preprocess(observation) converts Drone-v0's frames"
            )
        squeeze = lambda dims: [d for d in dims if d != 1]  # noqa: E731
        if array.ndim > 1 and squeeze(array.shape) != squeeze(self.input_shape):
            raise ValueError(
                f"an observation of shape {array.shape}: the policy takes {self.input_shape} "
                "(a flat array of its size works too); policy.preprocess(observation) converts navfi's environments' observations"
            )
        return _flat32(array)

    @property
    def input_shape(self) -> List[int]:
        """The input's shape (a named batch dimension is 1)."""
        return self._core.input_shape

    def sites(self) -> List[Dict[str, Any]]:
        """Every site: name, kind (parameter or inference), shape, format, words."""
        return [dict(zip(("name", "kind", "shape", "format", "words"), site)) for site in self._core.sites()]

    def q_values(self, observation: Any) -> np.ndarray:
        """The outputs of one pass of ``observation`` (the policy's input: of ``input_shape``
        or flat, float; see ``preprocess``) through the (faulted) sites."""
        return self._core.q_values(self._input(observation))

    def act(self, observation: Any) -> int:
        """The greedy action of ``observation`` (as ``q_values`` takes it): the largest
        output, ties to the lowest index, NaN never."""
        return self._core.act(self._input(observation))

    def inject(self, spec: SpecLike, seed: int = 0) -> FaultList:
        """Injects ``spec`` into the matching sites now; returns what was applied."""
        if seed < 0:
            raise ValueError(f"seed {seed}: must be at least 0")
        return FaultList(self._core.inject(_spec(spec), seed))

    def undo(self) -> None:
        """Ends every fault injected so far: the policy is fault-free again."""
        self._core.undo()


__all__.append("Policy")


def __dir__() -> List[str]:
    """The API only (``__all__``), not the helpers and imports the module holds."""
    return sorted(__all__)
