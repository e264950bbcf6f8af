"""Faults from Python: exact counts and bits, replay and undo, stuck bits kept by buffers."""

import pathlib
import warnings

import numpy as np
import pytest

import navfi


def weights(n=4000, seed=0):
    values = np.random.default_rng(seed).uniform(-2, 2, n).astype(np.float32)
    return navfi.round(values, "q1.4.11")


def test_an_exact_count_flips_exactly_that_many_bits_one_each():
    w = weights()
    before = navfi.encode(w, "q1.4.11")
    faults = navfi.inject(w, "flip:count=37", format="q1.4.11", seed=3)
    assert len(faults) == 37
    after = navfi.encode(w, "q1.4.11")
    rows = faults.rows()
    for row in rows:
        assert row["before"] ^ row["after"] == 1 << row["bit"]
        assert row["site"] == "array" and row["model"] == "flip"
    # Each changed word differs from before by exactly its faults' bits.
    changed = np.flatnonzero(before != after)
    expected = {}
    for row in rows:
        expected[row["index"]] = expected.get(row["index"], 0) ^ (1 << row["bit"])
    assert {int(i): int(before[i] ^ after[i]) for i in changed} == {i: m for i, m in expected.items() if m}


def test_the_same_seed_gives_the_same_faults_and_replay_reapplies_them():
    a, b = weights(), weights()
    fa = navfi.inject(a, "flip:ber=1e-3:bits=sign|integer", format="q1.4.11", seed=11)
    fb = navfi.inject(b, "flip:ber=1e-3:bits=sign|integer", format="q1.4.11", seed=11)
    assert fa.rows() == fb.rows() and len(fa) > 0
    assert all(row["bit"] >= 11 for row in fa.rows())  # sign and integer bits only
    fresh = weights()
    fa.replay(fresh)
    np.testing.assert_array_equal(fresh, a)
    fa.undo(a)
    np.testing.assert_array_equal(a, weights())
    other = navfi.inject(weights(), "flip:ber=1e-3:bits=sign|integer", format="q1.4.11", seed=12)
    assert other.rows() != fa.rows()


def test_site_patterns_pick_named_arrays_and_untouched_entries_keep_their_values():
    raw = np.random.default_rng(5).normal(0, 1, 500)  # float64, not on the format's grid
    sites = {"fc1.weights": raw.copy(), "fc1.bias": raw[:50].copy(), "fc2.weights": raw.copy()}
    faults = navfi.inject(sites, "stuck1:count=20:site=fc1.*", format="q1.4.11", seed=1)
    assert len(faults) == 20
    assert {row["site"] for row in faults.rows()} <= {"fc1.weights", "fc1.bias"}
    np.testing.assert_array_equal(sites["fc2.weights"], raw)
    touched = {row["index"] for row in faults.rows() if row["site"] == "fc1.weights"}
    untouched = [i for i in range(500) if i not in touched]
    np.testing.assert_array_equal(sites["fc1.weights"][untouched], raw[untouched])


def test_stuck_bits_survive_writes_in_a_buffer():
    buffer = navfi.Buffer("fc1.weights", navfi.Format("q1.4.11"), np.zeros(256, np.float32))
    faults = navfi.inject(buffer, "stuck1:count=6:bits=14", seed=2)
    assert len(faults) == 6 and buffer.stuck_bits == 6
    stuck = sorted({row["index"] for row in faults.rows()})
    for _ in range(3):  # a training loop writing new values
        buffer.write(np.full(256, 0.25, np.float32))
        values = buffer.values
        assert values[stuck].tolist() == [8.25] * len(stuck)  # bit 14 is 8.0
        assert np.count_nonzero(values != 0.25) == len(stuck)
    buffer.clear_stuck()
    buffer.write(np.full(256, 0.25, np.float32))
    assert (buffer.values == 0.25).all()


def test_memory_faults_in_buffers_undo_and_one_read_faults_end():
    buffer = navfi.Buffer("out", navfi.Format("fp16"), np.linspace(-1, 1, 64, dtype=np.float32))
    start = buffer.words.copy()
    faults = navfi.inject([buffer], "flip:count=9", seed=4)
    assert (buffer.words != start).sum() >= 1
    faults.undo([buffer])
    np.testing.assert_array_equal(buffer.words, start)
    navfi.inject(buffer, "flip:count=3:mode=transient-1", seed=4)
    assert (buffer.values != navfi.decode(start, "fp16")).sum() >= 1
    assert buffer.clear_read_faults() == 3
    np.testing.assert_array_equal(buffer.values, navfi.decode(start, "fp16"))


def test_bad_input_raises_value_error_with_navfis_message():
    with pytest.raises(ValueError, match="bogus"):
        navfi.FaultSpec("bogus:ber=1")
    with pytest.raises(ValueError, match="transient-1"):
        navfi.inject(weights(), "flip:count=1:mode=transient-1", format="q1.4.11")
    with pytest.raises(ValueError, match="format"):
        navfi.inject(weights(), "flip:count=1")
    with pytest.raises(ValueError):
        navfi.inject(weights(10), "flip:count=1000", format="q1.4.11")
    with pytest.raises(ValueError, match="exponent"):
        navfi.inject(weights(), "flip:count=1:bits=exponent", format="q1.4.11")
    with pytest.raises(ValueError, match="read-only"):
        frozen = weights()
        frozen.flags.writeable = False
        navfi.inject(frozen, "flip:count=1", format="q1.4.11")


def test_rows_load_into_pandas_when_it_is_there():
    pd = pytest.importorskip("pandas")
    faults = navfi.inject(weights(), "flip:count=5", format="q1.4.11", seed=9)
    frame = faults.to_pandas()
    assert isinstance(frame, pd.DataFrame) and len(frame) == 5


def test_an_onnx_policy_is_driven_and_faulted_from_python():
    import json
    import pathlib

    fixtures = pathlib.Path(__file__).resolve().parents[2] / "crates/navfi-nn/tests/onnx"
    expected = json.loads((fixtures / "cnn.json").read_text())
    policy = navfi.Policy.load(str(fixtures / "cnn.onnx"), weight_format="fp32", activation_format="fp32")
    assert policy.input_shape == [1, 3, 20, 20]
    names = [site["name"] for site in policy.sites()]
    assert names[:2] == ["conv1.weight", "conv1.bias"] and names[-1] == "actions"
    described = repr(policy)
    assert described.startswith(f"<navfi.Policy {str(fixtures / 'cnn.onnx')!r}: input [1, 3, 20, 20], ") and "(fp32)>" in described, described
    observation = np.array(expected["inputs"][0], dtype=np.float32).reshape(1, 3, 20, 20)
    clean = policy.q_values(observation)
    np.testing.assert_allclose(clean, expected["outputs"][0], rtol=1e-5, atol=1e-7)
    assert policy.act(observation) == int(np.argmax(clean))
    faults = policy.inject("stuck1:count=4:bits=30:site=fc*.weight", seed=3)
    assert len(faults) == 4 and {r["site"] for r in faults.rows()} <= {"fc1.weight", "fc2.weight"}
    faulted = policy.q_values(observation)
    assert not np.array_equal(faulted, clean)
    assert np.array_equal(policy.q_values(observation), faulted)  # stuck: pass after pass
    policy.undo()
    np.testing.assert_array_equal(policy.q_values(observation), clean)
    with pytest.raises(ValueError, match="Erf"):
        navfi.Policy.load(str(fixtures / "unsupported.onnx"))
    with pytest.raises(ValueError, match="takes 1200"):
        policy.q_values(np.zeros(5))


def test_a_policy_file_of_navfi_import_loads_in_its_own_formats(navfi_bin, tmp_path):
    import pathlib
    import subprocess

    fixtures = pathlib.Path(__file__).resolve().parents[2] / "crates/navfi-nn/tests/onnx"
    states = tmp_path / "states.npy"
    np.save(states, np.eye(25, dtype=np.float32))
    policy_file = tmp_path / "grid.navfi"
    subprocess.run(
        [navfi_bin, "import", str(fixtures / "grid.onnx"), "--weight-format", "q1.4.11", "--activation-format", "q1.7.8",
         "--guard-profile", str(states), "-o", str(policy_file)],
        check=True, capture_output=True,
    )
    model = navfi.Policy.load(str(fixtures / "grid.onnx"), weight_format="q1.4.11", activation_format="q1.7.8")
    # The formats given are not the file's: it keeps the ones navfi import chose.
    imported = navfi.Policy.load(str(policy_file), weight_format="fp32", activation_format="fp32")
    assert [s["format"] for s in imported.sites()] == [s["format"] for s in model.sites()]
    for state in range(25):
        one_hot = np.eye(25, dtype=np.float32)[state]
        np.testing.assert_array_equal(imported.q_values(one_hot), model.q_values(one_hot))
    # The shortest paths of the middle map start down or right from the source; three stuck
    # sign bits in the output weights change Q-values, pass after pass.
    assert imported.act(np.eye(25, dtype=np.float32)[0]) in (1, 3)
    imported.inject("stuck1:count=3:bits=15:site=fc2.weight", seed=1)
    assert any(not np.array_equal(imported.q_values(s), model.q_values(s)) for s in np.eye(25, dtype=np.float32))


def test_a_site_pattern_that_matches_nothing_is_refused_naming_the_sites():
    arrays = {"fc1.weight": weights(), "fc2.weight": weights(seed=1)}
    before = {name: a.copy() for name, a in arrays.items()}
    with pytest.raises(ValueError, match=r"site `nosuch` matches none of the sites \(fc1.weight, fc2.weight\)"):
        navfi.inject(arrays, "flip:ber=0.1:site=nosuch", format="q1.4.11", seed=1)
    for name in arrays:
        np.testing.assert_array_equal(arrays[name], before[name])
    buffer = navfi.Buffer("w", navfi.Format("q1.4.11"), weights())
    with pytest.raises(ValueError, match=r"matches none of the sites \(w\)"):
        navfi.inject(buffer, "flip:ber=0.1:site=x", seed=1)
    fixtures = pathlib.Path(__file__).resolve().parents[2] / "crates/navfi-nn/tests/onnx"
    policy = navfi.Policy.load(str(fixtures / "cnn.onnx"), weight_format="fp32", activation_format="fp32")
    with pytest.raises(ValueError, match="matches none of the sites"):
        policy.inject("flip:ber=0.1:site=nosuch", seed=1)


def test_values_a_format_cannot_hold_are_said_with_what_their_words_become():
    values = np.array([0.5, np.nan, 100.0, -100.0, 1.0], dtype=np.float32)
    with pytest.warns(RuntimeWarning, match=r"site array: 2 values outside .* saturated .* and 1 NaN values stored as 0"):
        navfi.inject(values.copy(), "flip:count=1", format="q1.4.11", seed=1)
    with pytest.raises(ValueError, match="1 NaN values stored as 0"):
        navfi.inject(values.copy(), "flip:count=1", format="q1.4.11", seed=1, unrepresentable="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        navfi.inject(values.copy(), "flip:count=1", format="q1.4.11", seed=1, unrepresentable="ignore")
        # Values a format holds say nothing; NaN is a float format's own value.
        navfi.inject(weights(), "flip:count=1", format="q1.4.11", seed=1)
        navfi.inject(np.array([np.nan, 1.0], dtype=np.float32), "flip:count=1", format="fp16", seed=1)
    with pytest.warns(RuntimeWarning, match="rounded to infinity"):
        navfi.inject(np.array([1e6, 1.0], dtype=np.float32), "flip:count=1", format="fp16", seed=1)


def test_dir_shows_the_api_only():
    shown = dir(navfi)
    assert shown == sorted(navfi.__all__)
    assert {"Policy", "Store", "inject", "Format"} <= set(shown)
    assert not {"np", "json", "warnings", "Any", "_navfi"} & set(shown)
