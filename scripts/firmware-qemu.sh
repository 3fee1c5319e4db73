#!/usr/bin/env bash
# fpr-core on an emulated Cortex-M7 (issue 16): builds crates/fpr-firmware (release,
# thumbv7em-none-eabihf, -C target-cpu=cortex-m7) and runs it in QEMU's mps2-an500 board.
# The firmware builds the two-drone robot from the robot file compiled in
# (crates/fpr-firmware/src/robots/, `fpr export rust`), runs ExperimentEstimator and the
# two-drone controller over the replay compiled in (crates/fpr-firmware/replay/*.bin,
# `fpr export replay`), compares every rotor command with the host flight's (1e-9
# relative) and exits through semihosting: 0 only if everything agreed.
# Exits non-zero on a build failure, a mismatch, a panic, or a firmware that does not
# finish within the timeout. Installs qemu-system-arm (Debian) if missing, when root;
# otherwise warns loudly and skips the run (CI=true: a failure).
# Usage: scripts/firmware-qemu.sh     (from anywhere)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

if ! command -v qemu-system-arm >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing qemu-system-arm (apt-get)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends qemu-system-arm) >/dev/null 2>&1 ||
        echo "warning: apt-get could not install qemu-system-arm"
fi
QEMU=""
if command -v qemu-system-arm >/dev/null 2>&1; then
    QEMU=$(command -v qemu-system-arm)
    echo "qemu: $QEMU ($("$QEMU" --version | head -1))"
else
    echo "!!!!!!!! WARNING: no qemu-system-arm (Debian package qemu-system-arm): the firmware will be built but NOT run !!!!!!!!"
    [ "${CI:-}" != "true" ] || { echo "CI=true: qemu-system-arm must be installed"; exit 1; }
fi

if ! rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
    rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 || {
        echo "!!!!!!!! WARNING: could not install the thumbv7em-none-eabihf target: the firmware was NOT built !!!!!!!!"
        [ "${CI:-}" != "true" ] || { echo "CI=true: the firmware must be built"; exit 1; }
        exit 0
    }
fi

# The firmware crate is its own workspace (excluded from the root one); its
# .cargo/config.toml (target, rustflags, target dir) is read from its directory.
(cd crates/fpr-firmware && cargo build --release --locked)
ELF="$ROOT/target/thumbv7em-none-eabihf/release/fpr-firmware"
REPLAY=$(ls crates/fpr-firmware/replay/*.bin)

# Sizes from the section headers (readelf reads any ELF).
if command -v readelf >/dev/null 2>&1; then
    declare -A SZ=([.vector_table]=0 [.text]=0 [.rodata]=0 [.data]=0 [.bss]=0 [.uninit]=0)
    while read -r name size; do
        SZ[$name]=$((16#$size))
    done < <(readelf -S -W "$ELF" | sed -n 's/.*\] \(\.[a-z_]*\) \+[A-Z_]\+ \+[0-9a-f]\+ [0-9a-f]\+ \([0-9a-f]\+\) .*/\1 \2/p')
    R=$(stat -c %s "$REPLAY")
    FLASH=$((SZ[.vector_table] + SZ[.text] + SZ[.rodata] + SZ[.data]))
    echo "image: flash $FLASH B (.text ${SZ[.text]}, .rodata ${SZ[.rodata]} of which the replay $R, .vector_table ${SZ[.vector_table]}, .data ${SZ[.data]}); without the replay $((FLASH - R)) B"
    echo "image: static RAM $((SZ[.data] + SZ[.bss] + SZ[.uninit])) B (.data ${SZ[.data]}, .bss ${SZ[.bss]} with the heap arena)"
fi

[ -n "$QEMU" ] || exit 0
LOG=$(mktemp)
trap 'rm -f "$LOG"' EXIT
# -icount shift=0: 1 ns of virtual time per instruction (the firmware counts
# instructions with SysTick); the replay is deterministic, so is the run.
set +e
timeout 300 "$QEMU" -machine mps2-an500 -cpu cortex-m7 -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$ELF" | tee "$LOG"
RC=${PIPESTATUS[0]}
set -e
if [ "$RC" = 124 ]; then
    echo "firmware-qemu: the firmware did not finish within 300 s"
    exit 1
fi
if [ "$RC" != 0 ] || ! grep -q '^fpr-firmware: PASS' "$LOG"; then
    echo "firmware-qemu: FAILED (QEMU exit code $RC)"
    exit 1
fi
echo "firmware-qemu: passed"
