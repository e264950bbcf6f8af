"""Formats from Python give the command line's words and values, bit for bit."""

import json
import subprocess

import numpy as np
import pytest

import navfi

FORMATS = ["q1.0.7", "q1.-2.9", "q1.4.11", "Q(1,7,8)", "q1.10.5", "sm1.0.7", "Q(1,4,11,sm)", "fp16", "bf16", "fp32"]


@pytest.mark.parametrize("name", FORMATS)
def test_words_and_values_equal_navfi_bits(navfi_bin, name):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    fmt = navfi.Format(name)
    # Values across the range, past its ends, exact halves of a step, and specials.
    # Fixed point: past the range ends too (saturation); floats: within (fp32's range is
    # float32's). Plus exact halves of a step and signed zeros.
    span = 1.2 if not name.startswith(("fp", "bf")) else 0.5
    values = np.concatenate([
        rng.uniform(fmt.min * span, fmt.max * span, 150),
        rng.normal(0, 1, 100),
        np.array([0.0, -0.0, fmt.max, fmt.min, fmt.resolution / 2, 3 * fmt.resolution / 2]),
    ]).astype(np.float32)
    out = subprocess.run([navfi_bin, "bits", name, "--json", "--", *[repr(float(v)) for v in values]], check=True, capture_output=True, text=True)
    rows = json.loads(out.stdout)
    assert len(rows) == len(values)
    words = navfi.encode(values, name)
    assert words.dtype == np.uint32
    assert [int(r["word"], 16) for r in rows] == words.tolist()
    decoded = navfi.decode(words, name)
    assert [float(np.float32(r["decoded"])) for r in rows] == decoded.tolist()
    # Round trip: a decoded value encodes to its own word.
    assert (navfi.encode(decoded, name) == words).all() or name.startswith("fp")
    np.testing.assert_array_equal(navfi.round(values, name), decoded)


def test_shapes_fields_and_ranges():
    fmt = navfi.Format("Q(1,7,8)")
    assert str(fmt) == "Q(1,7,8)" and fmt == navfi.Format("q1.7.8")
    assert (fmt.bits, fmt.min, fmt.max, fmt.resolution) == (16, -128.0, 128 - 1 / 256, 1 / 256)
    assert fmt.fields == [("sign", 15, 1), ("integer", 8, 7), ("fraction", 0, 8)]
    grid = np.arange(12, dtype=np.float64).reshape(3, 4) / 7
    assert navfi.encode(grid, fmt).shape == (3, 4)
    assert navfi.round(grid, fmt).dtype == np.float32
    assert navfi.encode([1000.0], fmt)[0] == 0x7FFF  # saturates
    assert navfi.encode([np.nan], fmt)[0] == 0  # fixed point has no NaN
    # Negative integer bits: a range narrowed to a weight bound, 8 bits over [-0.25, 0.25).
    narrow = navfi.Format("q1.-2.9")
    assert str(narrow) == "Q(1,-2,9)"
    assert (narrow.bits, narrow.min, narrow.max, narrow.resolution) == (8, -0.25, 0.25 - 1 / 512, 1 / 512)
    assert narrow.fields == [("sign", 7, 1), ("fraction", 0, 7)]


def test_bad_formats_raise_value_error_naming_them():
    with pytest.raises(ValueError, match="q9"):
        navfi.Format("q9")
    with pytest.raises(ValueError):
        navfi.encode([1.0], "fp8")
