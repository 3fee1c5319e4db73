#!/usr/bin/env bash
# The README's test command: installs what it needs, then runs every check.
# Usage: scripts/test-all.sh        (from anywhere; CI=true makes warnings fatal the same way)
set -euo pipefail
cd "$(dirname "$0")/.."

# Each step prints its start and the previous step's duration; the summary at the end
# lists them all, so a slow CI run says where its time went.
T0=$(date +%s)
TLAST=$T0
TIMES=""
LAST=""
step() {
    local now
    now=$(date +%s)
    [ -z "$LAST" ] || TIMES="$TIMES$(printf '%6d s  %s' $((now - TLAST)) "$LAST")"$'\n'
    TLAST=$now
    LAST="$*"
    printf '\n==> [%d s] %s\n' $((now - T0)) "$*"
}
SKIPPED=""

step "toolchain components"
rustup component add rustfmt clippy >/dev/null 2>&1 || echo "warning: could not add rustfmt/clippy with rustup (assuming present)"

step "format check"
cargo fmt --all -- --check

step "clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "tests (Rust workspace)"
cargo test --workspace --exclude fpr-py

step "fpr-daemon and fpr-sitl binaries (spawned by the Python end-to-end test)"
# The test profile (optimised, in target/debug). The tests above built both: fpr-sitl for
# fpr-sim's integration tests (`cargo test` puts it in target/debug), fpr-daemon by
# crates/fpr-sim/tests/sitl.rs (`daemon_exe`) with exactly the command below, so both are
# no-ops. Another package selection (`-p fpr-daemon -p fpr-sim --bins`) resolves other
# features and compiles fpr-daemon and fpr-sim once more.
cargo build --profile test -j2 -p fpr-daemon --bin fpr-daemon
[ -x target/debug/fpr-sitl ] || cargo build --profile test -p fpr-sim --bin fpr-sitl

step "README main job, exactly as written (short --duration), and \`fpr\` installed by cargo install"
# scripts/readme-commands.sh runs the README's main-job commands from the checkout root
# with `--duration 1 --quiet` appended, fails if one fails or writes no log, then
# installs `fpr` with the README's `cargo install` line (into target/install) and flies
# it from a directory outside the checkout.
scripts/readme-commands.sh

step "system packages: check_urdf (ROS urdfdom) for the URDF export test"
if ! command -v check_urdf >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq liburdfdom-tools) >/dev/null 2>&1 ||
        echo "warning: apt-get could not install liburdfdom-tools"
fi
if command -v check_urdf >/dev/null 2>&1; then
    echo "check_urdf: $(command -v check_urdf)"
else
    echo "!!!!!!!! WARNING: no check_urdf (Debian liburdfdom-tools): its URDF check will be skipped !!!!!!!!"
    [ "${CI:-}" != "true" ] || { echo "CI=true: check_urdf must be installed"; exit 1; }
    SKIPPED="$SKIPPED check_urdf"
fi

step "Python package fpr: wheel (maturin build --release, abi3), fresh venv, python -m fpr fly, pytest"
# The test venv (target/pyenv) is kept between runs; the wheel build only rebuilds what
# changed. Needs PyPI once (maturin, numpy, pytest, matplotlib for the plotting tests,
# pin for the Pinocchio comparisons, gymnasium for fpr.gym, pyarrow for fpr.campaign, ray
# for its Ray backend: with CI=true its test fails rather than skips without Ray).
# A clean release build of the extension (fpr-core + fpr-sim + rapier3d + iceoryx2
# through fpr-daemon) takes ~5-7 min on 2 cores.
PYENV="$PWD/target/pyenv"
if [ ! -x "$PYENV/bin/python" ]; then
    python3 -m venv "$PYENV"
fi
"$PYENV/bin/python" -m pip install -q --disable-pip-version-check "maturin>=1.9,<2" numpy pytest matplotlib pin gymnasium pyarrow ray
rm -rf target/wheels
(cd crates/fpr-py && "$PYENV/bin/maturin" build --release --out ../../target/wheels)
WHEEL=$(ls target/wheels/fpr-*.whl)
echo "wheel: $WHEEL"
# A fresh venv with nothing but the wheel (and numpy, its one dependency, from PyPI):
# what a user gets from `pip install fpr-*.whl`.
FRESH="$PWD/target/wheel-venv"
rm -rf "$FRESH"
python3 -m venv "$FRESH"
"$FRESH/bin/python" -m pip install -q --disable-pip-version-check "$WHEEL"
SCRATCH=$(mktemp -d)
(cd "$SCRATCH" && "$FRESH/bin/python" -m fpr fly --duration 1 --quiet --out fresh.mcap)
test -s "$SCRATCH/fresh.mcap" || { echo "python -m fpr fly wrote no log"; exit 1; }
rm -rf "$SCRATCH"
"$PYENV/bin/python" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"
# -rs: every skipped test is listed in the summary with its reason.
"$PYENV/bin/python" -m pytest -q -rs crates/fpr-py/tests

step "firmware: fpr-core on an emulated Cortex-M7 (thumbv7em-none-eabihf, QEMU mps2-an500)"
# Replaces the former no_std cross build of fpr-core: the firmware (crates/fpr-firmware,
# its own workspace) builds fpr-core without std for thumbv7em-none-eabihf, then runs
# the estimator and the two-drone controller over a recorded host flight in QEMU and
# fails on any difference above 1e-9 relative (issue 16). The script installs
# qemu-system-arm and the target when it can, warns loudly otherwise (CI=true: fails).
scripts/firmware-qemu.sh
if ! command -v qemu-system-arm >/dev/null 2>&1 || ! rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
    SKIPPED="$SKIPPED firmware-qemu"
fi

step "benchmarks compile (test profile: the artefacts of the tests above)"
# `cargo bench --no-run` would build the whole workspace a third time (bench profile,
# with the dev-dependencies' features): ~5 min for what clippy --all-targets has already
# type-checked. Linking them in the test profile proves they build; `cargo bench` runs them.
cargo test --workspace --exclude fpr-py --benches --no-run

step "done"
printf '\nstep durations:\n%s%6d s  total\n' "$TIMES" $(($(date +%s) - T0))

if [ -n "$SKIPPED" ]; then
    printf '\nchecks passed, but SKIPPED:%s\n' "$SKIPPED"
else
    printf '\nall checks passed\n'
fi
