#!/usr/bin/env bash
# Fresh-machine check: clone this repository into a temporary folder and run the two
# commands of the README's first code block (main job, tests) exactly as written there.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
git clone -q "$repo" "$work/asteroid-hover"
cd "$work/asteroid-hover"
# The README's first ```sh block: one command per line, comments after '#'.
mapfile -t commands < <(awk '/^```sh/{inblock=1; next} /^```/{if (inblock) exit} inblock' README.md \
                        | sed 's/#.*//' | sed 's/[[:space:]]*$//' | grep -v '^$')
if [ "${#commands[@]}" -ne 2 ]; then
    echo "fresh-clone check: expected 2 commands in the README's first code block, found ${#commands[@]}" >&2
    exit 1
fi
for cmd in "${commands[@]}"; do
    echo "fresh-clone check: $cmd"
    bash -c "$cmd"
done
