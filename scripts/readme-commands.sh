#!/usr/bin/env bash
# The README's main-job commands, run exactly as written (from the checkout root, as the
# README implies) with `--duration 1 --quiet` appended (the last option wins), each
# checked for its exit status and its MCAP log; then the README's `cargo install` line
# and `fpr fly` from a directory outside the checkout.
# Usage: scripts/readme-commands.sh   (from anywhere; run by scripts/test-all.sh)
set -euo pipefail
cd "$(dirname "$0")/.."

# The fenced sh block that follows the "Main job" paragraph.
mapfile -t cmds < <(awk '/^Main job/ {m = 1} m && /^```sh/ {b = 1; next} b && /^```/ {exit} b' README.md |
    sed 's/[[:space:]]*#.*$//' | grep -E '^cargo run ')
[ "${#cmds[@]}" -ge 1 ] || { echo "readme-commands: no main-job command found in README.md"; exit 1; }

for c in "${cmds[@]}"; do
    # The log the command writes: --out FILE, or <scenario>.mcap in the current directory.
    out=$(sed -nE 's/.*(--out|-o) +([^ ]+).*/\2/p' <<<"$c")
    echo "+ $c --duration 1 --quiet"
    start=$(date +%s%N)
    # Word splitting of the README's command is intended: it is a plain command line.
    # shellcheck disable=SC2086
    stdout=$($c --duration 1 --quiet)
    printf '%s\n' "$stdout" | tail -n 3
    if [ -z "$out" ]; then
        out=$(sed -nE 's/^log: ([^ ]+) .*/\1/p' <<<"$stdout")
    fi
    [ -n "$out" ] && [ -s "$out" ] || { echo "readme-commands: \`$c\` wrote no log ($out)"; exit 1; }
    ms=$((($(date +%s%N) - start) / 1000000))
    printf '  ok: %s (%s bytes) in %d ms\n' "$out" "$(stat -c %s "$out")" "$ms"
    rm -f "$out"
done

# The README's install block: `cargo install ...` into target/install (CARGO_INSTALL_ROOT,
# so a developer's own ~/.cargo/bin is left alone; with --path it builds in the
# workspace's target directory, reusing the release build above), then each of its `fpr`
# lines from a directory outside the checkout, with the installed binaries first on PATH.
mapfile -t block < <(awk '/^```sh/ {b = 1; n = ""; next} b && /^```/ {if (n ~ /cargo install /) {printf "%s", n; exit} b = 0; next} b {n = n $0 "\n"}' README.md |
    sed 's/[[:space:]]*#.*$//' | grep -v '^$')
[ "${#block[@]}" -ge 2 ] || { echo "readme-commands: no install block (cargo install + fpr ...) in README.md"; exit 1; }
root="$PWD"
scratch=$(mktemp -d)
for c in "${block[@]}"; do
    case "$c" in
    "cargo install "*)
        echo "+ $c"
        # shellcheck disable=SC2086
        CARGO_INSTALL_ROOT="$root/target/install" $c
        ;;
    "fpr "*)
        out=$(sed -nE 's/.*(--out|-o) +([^ ]+).*/\2/p' <<<"$c")
        extra=""
        case "$c" in "fpr fly "*) extra="--duration 1 --quiet" ;; esac
        echo "+ (cd $scratch) $c $extra"
        # shellcheck disable=SC2086
        (cd "$scratch" && PATH="$root/target/install/bin:$PATH" $c $extra | tail -n 2)
        [ -z "$out" ] || [ -s "$scratch/$out" ] || { echo "readme-commands: \`$c\` wrote nothing ($out)"; exit 1; }
        ;;
    *) echo "readme-commands: unexpected line in the install block: $c"; exit 1 ;;
    esac
done
# The README's identification block (the fenced sh block with `fpr identify`), flown
# whole (identification needs the 60 s exciting flights: a 1 s one is refused as too
# little excitation), in the scratch directory, with the installed fpr.
mapfile -t ident < <(awk '/^```sh/ {b = 1; n = ""; next} b && /^```/ {if (n ~ /fpr identify /) {printf "%s", n; exit} b = 0; next} b {n = n $0 "\n"}' README.md |
    sed 's/[[:space:]]*#.*$//' | grep -v '^$')
[ "${#ident[@]}" -ge 3 ] || { echo "readme-commands: no identification block (fpr identify ...) in README.md"; exit 1; }
for c in "${ident[@]}"; do
    case "$c" in "fpr "*) ;; *) echo "readme-commands: unexpected line in the identification block: $c"; exit 1 ;; esac
    out=$(sed -nE 's/.*(--out|-o) +([^ ]+).*/\2/p' <<<"$c")
    extra=""
    case "$c" in "fpr fly "*) extra="--quiet" ;; esac
    echo "+ (cd $scratch) $c $extra"
    # shellcheck disable=SC2086
    (cd "$scratch" && PATH="$root/target/install/bin:$PATH" $c $extra | tail -n 4)
    [ -z "$out" ] || [ -s "$scratch/$out" ] || { echo "readme-commands: \`$c\` wrote nothing ($out)"; exit 1; }
done
"$root/target/install/bin/fpr" scenarios >/dev/null
"$root/target/install/bin/fpr-sitl" --help >/dev/null
rm -rf "$scratch"
echo "readme-commands: the README's main-job commands, the installed fpr and the identification block work"
