#!/usr/bin/env bash
# The main job: set up, evaluate the PID baseline (Table III shape), export the default policy to C
# with its Cortex-A53 budget estimate, and run the exported self-test under qemu.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
mkdir -p runs
rajs-eval --policy baseline --episodes 10000 --seed 0 --json runs/baseline.json --no-progress
rajs-eval --policy baseline --episodes 10000 --seed 0 --no-wind --json runs/baseline_no_wind.json --no-progress
rajs-eval --policy baseline-ff --episodes 10000 --seed 0 --json runs/baseline_ff.json --no-progress
rajs-export onnx --policy policies/untrained.pt -o runs/untrained.onnx
rajs-export c --policy policies/untrained.pt -o runs/c
cmake -S embedded_c -B runs/embedded_c_build -DCMAKE_TOOLCHAIN_FILE="$PWD/embedded_c/cmake/aarch64-linux-gnu.cmake" >/dev/null
cmake --build runs/embedded_c_build -j2 >/dev/null
(cd runs/embedded_c_build && ctest --output-on-failure)
