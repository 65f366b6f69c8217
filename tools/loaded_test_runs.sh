#!/usr/bin/env bash
# The suite on a loaded machine (issue 29): `make test` in two clean clones of this checkout's HEAD at
# once, ROUNDS times in a row (default 3); every run must pass.  Each clone's .venv is made first
# (`make .venv/.installed`, one clone after the other, not timed); then each round starts both suites
# together and waits for both.  Prints, per round and clone, the exit code, the wall time and pytest's
# closing line; the full outputs are kept in OUT (default build/loaded-runs, in this checkout).
# Exits 1 if any run failed.  It takes the whole machine for ROUNDS times a loaded suite's time.
# Usage: bash tools/loaded_test_runs.sh [ROUNDS] [OUT]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rounds="${1:-3}"
out="$(mkdir -p "${2:-$repo/build/loaded-runs}" && cd "${2:-$repo/build/loaded-runs}" && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
commit="$(git -C "$repo" rev-parse HEAD)"
echo "loaded runs: $rounds rounds of two make test at once, commit $commit, $(nproc) cores, $(date -u +%FT%TZ)"
for clone in a b; do
    git clone -q "$repo" "$work/$clone"
    git -C "$work/$clone" checkout -q "$commit"
    make -s -C "$work/$clone" .venv/.installed >"$out/venv-$clone.log" 2>&1
done
failed=0
for round in $(seq 1 "$rounds"); do
    declare -A pid=()
    for clone in a b; do
        # each suite records its own wall time (the second one waited for may have ended first)
        (cd "$work/$clone" && s=$(date +%s) && rc=0 && { make test || rc=$?; } &&
         echo "$(( $(date +%s) - s ))" >"$out/round$round-$clone.wall" && exit "$rc") >"$out/round$round-$clone.log" 2>&1 &
        pid[$clone]=$!
    done
    for clone in a b; do
        rc=0
        wait "${pid[$clone]}" || rc=$?
        summary="$(grep -E '(passed|failed|error).* in [0-9.]+s' "$out/round$round-$clone.log" | tail -1 || true)"
        echo "round $round, clone $clone: exit $rc, $(cat "$out/round$round-$clone.wall" 2>/dev/null || echo '?') s wall: ${summary:-no pytest summary}"
        [ "$rc" -eq 0 ] || failed=1
    done
    echo "round $round: load average $(cut -d' ' -f1-3 /proc/loadavg) at its end, $(date -u +%FT%TZ)"
done
if [ "$failed" -ne 0 ]; then
    echo "loaded runs: FAILED (outputs in $out)"
    exit 1
fi
echo "loaded runs: all $((2 * rounds)) passed (outputs in $out)"
