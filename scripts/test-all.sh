#!/usr/bin/env bash
# The README's test command: installs what it needs, then runs every check.
# Usage: scripts/test-all.sh        (from anywhere; CI=true makes warnings fatal the same way)
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }

step "toolchain components"
rustup component add rustfmt clippy >/dev/null 2>&1 || echo "warning: could not add rustfmt/clippy with rustup (assuming present)"

step "format check"
cargo fmt --all -- --check

step "clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "tests (Rust workspace)"
cargo test --workspace --exclude fpr-py

step "fpr-daemon and fpr-sitl binaries (spawned by the Python end-to-end test)"
# The test profile (optimised, in target/debug), as `cargo test` above builds them.
cargo build --profile test -p fpr-daemon -p fpr-sim --bins

step "Python package fpr (venv target/pyenv, pip install ./crates/fpr-py, pytest)"
# The venv is kept between runs: the second run only rebuilds what changed (~5 s).
# Needs PyPI once (maturin, numpy, pytest, matplotlib for the plotting tests);
# --no-build-isolation builds with the venv's maturin instead of fetching it again for
# every build. A clean release build of the extension (fpr-core + fpr-sim + rapier3d +
# iceoryx2 through fpr-daemon) takes ~5-7 min on 2 cores; later runs rebuild only what changed.
PYENV="$PWD/target/pyenv"
if [ ! -x "$PYENV/bin/python" ]; then
    python3 -m venv "$PYENV"
fi
"$PYENV/bin/python" -m pip install -q --disable-pip-version-check "maturin>=1.9,<2" numpy pytest matplotlib pin
# The maturin build backend runs the `maturin` executable from PATH.
PATH="$PYENV/bin:$PATH" "$PYENV/bin/python" -m pip install -q --disable-pip-version-check \
    --no-build-isolation ./crates/fpr-py
"$PYENV/bin/python" -m pytest -q crates/fpr-py/tests

step "no_std cross build of fpr-core (thumbv7em-none-eabihf)"
if rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 || rustup target list --installed | grep -q thumbv7em-none-eabihf; then
    cargo build -p fpr-core --no-default-features --target thumbv7em-none-eabihf
else
    echo "!!!!!!!! WARNING: could not install the thumbv7em-none-eabihf target: the no_std build was NOT checked !!!!!!!!"
fi

step "benchmarks compile"
cargo bench --workspace --exclude fpr-py --no-run

printf '\nall checks passed\n'
