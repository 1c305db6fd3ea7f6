#!/usr/bin/env bash
# The wheel as a user gets it: build the wheel and the sdist, install the wheel (with its dependencies, at the
# versions of ci/constraints.txt) into a fresh venv outside the checkout, and run a --quick study from an empty
# folder with the `sts-jax` command, so the models, configs and reference data must come from the wheel.
# Usage: ci/wheel_check.sh [STUDY]   (STUDY: a shipped config's name, default paper). Exit status: the first failure.
# STS_JAX_WHEEL_PINS="mujoco==4.2.0 mujoco-mjx==4.2.0" tries other ends of the ranges: each pin replaces every
# constraint whose name starts with the pin's name (mujoco: mujoco-core, mujoco-mjx, ... too).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
study=${1:-paper}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q build
"$work/venv/bin/python" -m build -q --outdir "$work/dist" "$root" 2>&1 | tail -n 3 || {
    echo "python -m build unavailable: wheel only, through pip"
    "$work/venv/bin/python" -m pip wheel -q --no-deps -w "$work/dist" "$root"
}
ls "$work/dist"
constraints="$root/ci/constraints.txt"
pins=${STS_JAX_WHEEL_PINS:-}
if [ -n "$pins" ]; then
    names=$(for p in $pins; do echo "${p%%[=<>~!]*}"; done | paste -sd'|')
    grep -v -i -E "^($names)" "$root/ci/constraints.txt" > "$work/constraints.txt"
    constraints="$work/constraints.txt"
fi
# shellcheck disable=SC2086  # the pins are words
"$work/venv/bin/python" -m pip install -q -c "$constraints" "$work"/dist/sts_jax-*.whl $pins
"$work/venv/bin/python" -m pip list 2>/dev/null | grep -i -E '^(jax|jaxlib|mujoco|mujoco-mjx) '
mkdir "$work/empty" && cd "$work/empty"
"$work/venv/bin/sts-jax" --help > /dev/null
STS_JAX_CACHE=0 "$work/venv/bin/sts-jax" tune --quick --config "$study" --no-video --out out
test -s out/summary.json
"$work/venv/bin/python" -c "import sts_jax, pathlib; assert 'site-packages' in sts_jax.__file__, sts_jax.__file__"
echo "wheel check passed: $study --quick from an empty folder"
