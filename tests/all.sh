#!/usr/bin/env bash
# The project's one test command (README.md shows it; .ci/run calls it): cargo's tests, then
# the Python package built into .venv (created on the first run; later runs reuse it and
# cargo's build cache) and its pytest suite against the navfi binary cargo just built.
#
# Needs Rust and Python 3.9+ with venv; pip fetches maturin, numpy, gymnasium, pytest, pandas
# and minigrid (the shipped MiniGrid campaign's test) from PyPI on the first run.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo test --locked

venv=.venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
export PATH="$PWD/$venv/bin:$PATH"
python -m pip install -q --disable-pip-version-check "maturin>=1.16,<2" "numpy>=1.21" "gymnasium>=1.0" "pytest>=7" "pandas>=1.5" "minigrid>=3,<4"
# The dev profile reuses what `cargo test` built (the numeric crates are optimised in it).
MATURIN_PEP517_ARGS="--profile dev" \
  python -m pip install -q --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps ./python
cargo build --locked -q -p navfi
NAVFI_BIN="$PWD/target/debug/navfi" python -m pytest -q python/tests
