#!/usr/bin/env bash
# Build the Python package and run its test suite (what CI runs), in a throwaway venv
# (EAMARL_PY_VENV, default target/py-venv) that this script fills from PyPI: maturin, numpy,
# pettingzoo, gymnasium, pytest, mpe2 + pygame to compare against, and tensorboard (its own
# reader reads the event files of `train.tensorboard`). The wheel is built by
# maturin in release mode into the workspace's target folder, so it reuses the release build
# of the eamarl crate that `cargo test --release` made.
#
#   python/test.sh [PYTEST ARGS...]
set -euo pipefail
cd "$(dirname "$0")"
venv=$(realpath -m "${EAMARL_PY_VENV:-../target/py-venv}")
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/pip" install -q "maturin>=1.16,<2" "numpy>=1.24" "gymnasium>=1.0" "pettingzoo==1.27.*" \
    "pytest>=8" "mpe2==1.1.1" pygame "tensorboard>=2.16"
rm -rf ../target/wheels/eamarl-*.whl
"$venv/bin/maturin" build --release --quiet --out ../target/wheels
"$venv/bin/pip" install -q --force-reinstall --no-deps ../target/wheels/eamarl-*.whl
# the CLI, for the tests that train and evaluate runs (already built by `cargo test --release`)
(cd .. && cargo build --release --quiet --bin eamarl)
export EAMARL_BIN="$(cd .. && realpath -m "${CARGO_TARGET_DIR:-target}")/release/eamarl"
[ -x "$EAMARL_BIN" ] || { echo "python/test.sh: no eamarl binary at $EAMARL_BIN" >&2; exit 1; }
# from outside the source folder, so the installed package (with its extension) is the one tested
cd tests
"$venv/bin/python" -m pytest -q -p no:cacheprovider "$@" .
