#!/usr/bin/env bash
# The main job: set up, evaluate the PID baseline (Table III shape) three ways, export the default policy
# to ONNX and C with its Cortex-A53 budget estimate, build the C just exported for aarch64 and run its
# self-test under qemu, then summarise what the numbers mean. Everything it writes goes to runs/.
set -euo pipefail
cd "$(dirname "$0")/.."

EPISODES="${EPISODES:-10000}"
step=0
banner() {
  step=$((step + 1))
  printf '\n==== step %d: %s\n' "$step" "$1"
}

banner "set up (Debian cross tools, .venv, the project)"
bash scripts/setup.sh
. .venv/bin/activate
mkdir -p runs

banner "evaluate the PID baseline, nominal plant with wind ($EPISODES episodes, seed 0) -> runs/baseline.json"
rajs-eval --policy baseline --episodes "$EPISODES" --seed 0 --json runs/baseline.json --no-progress --workers 2
banner "evaluate the PID baseline with the wind off (same episodes otherwise) -> runs/baseline_no_wind.json"
rajs-eval --policy baseline --episodes "$EPISODES" --seed 0 --no-wind --json runs/baseline_no_wind.json --no-progress
banner "evaluate the baseline with nominal-aerodynamics feed-forward, told the true wind -> runs/baseline_ff.json"
rajs-eval --policy baseline-ff --episodes "$EPISODES" --seed 0 --json runs/baseline_ff.json --no-progress

banner "evaluate the PPO-RAJS policy (policies/ppo-rajs.pt, the cascade's first stage; recipes/ppo-rajs-s.toml) -> runs/ppo_rajs.json"
rajs-eval --policy policies/ppo-rajs.pt --episodes "$EPISODES" --seed 0 --json runs/ppo_rajs.json --no-progress --workers 2
banner "evaluate the PPO-RAJS-S policy (policies/ppo-rajs-s.pt, the paper's method as a ten-stage cascade) -> runs/ppo_rajs_s.json"
rajs-eval --policy policies/ppo-rajs-s.pt --episodes "$EPISODES" --seed 0 --json runs/ppo_rajs_s.json --no-progress --workers 2
banner "evaluate the braking-aware guide alone (the classical peer) -> runs/guide.json"
rajs-eval --policy guide --episodes "$EPISODES" --seed 0 --json runs/guide.json --no-progress --workers 2
banner "evaluate the shipped policy (policies/shipped.pt: the guide copy + PPO, recipes/ppo-rajs-braking-copy-ppo-60m-std-up-gains-long.toml; the exporter's default) -> runs/shipped.json"
rajs-eval --policy policies/shipped.pt --episodes "$EPISODES" --seed 0 --json runs/shipped.json --no-progress --workers 2

banner "export the shipped policy (policies/shipped.pt) to ONNX -> runs/shipped.onnx"
rajs-export onnx --policy policies/shipped.pt -o runs/shipped.onnx
banner "export the same policy to C (its input features in the step function) with the Cortex-A53 budget check -> runs/c/"
rm -rf runs/c
rajs-export c --policy policies/shipped.pt -o runs/c

banner "cross-build runs/c/ (the C just exported) for aarch64 and run its self-test and bench smoke test under qemu"
rm -rf runs/embedded_c_build
cmake -S embedded_c -B runs/embedded_c_build -DRAJS_GENERATED_DIR="$PWD/runs/c" \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/embedded_c/cmake/aarch64-linux-gnu.cmake" >/dev/null
cmake --build runs/embedded_c_build -j2 >/dev/null
(cd runs/embedded_c_build && ctest --output-on-failure)

banner "fly the C just exported in the plant: on this host (c:runs/c), its aarch64 build under qemu over a pipe (pil:runs/c), and the torch golden reference it is verified against (golden:), 100 episodes each"
rajs-eval --policy c:runs/c --episodes 100 --seed 0 --json runs/c_loop.json --no-progress
rajs-eval --policy pil:runs/c --episodes 100 --seed 0 --json runs/pil_loop.json --no-progress
rajs-eval --policy golden:policies/shipped.pt --episodes 100 --seed 0 --json runs/golden_loop.json --no-progress

banner "summary"
python - <<'EOF'
import json

runs = [("PID baseline, wind U(0, 15) m/s", "runs/baseline.json", "8 %"),
        ("PID baseline, wind off", "runs/baseline_no_wind.json", "-"),
        ("baseline + nominal-aero feed-forward, told the wind", "runs/baseline_ff.json", "-"),
        ("PPO-RAJS (the cascade's first stage)", "runs/ppo_rajs.json", "-"),
        ("PPO-RAJS-S (the ten-stage cascade)", "runs/ppo_rajs_s.json", "97.4 %"),
        ("braking-aware guide alone", "runs/guide.json", "-"),
        ("guide copy + PPO, shipped and exported", "runs/shipped.json", "97.4 % (RAJS)")]
print(f"{'controller':<52} {'success':>8} {'landing':>8} {'mean F2':>8}   paper's success")
for name, path, paper in runs:
    s = json.load(open(path))
    print(f"{name:<52} {s['success_rate']:>8.4f} {s['landing_rate']:>8.4f} {s['f2']:>8.5f}   {paper}")
loop = {k: json.load(open(f"runs/{k}_loop.json")) for k in ("c", "pil", "golden")}
strip = lambda d: {k: v for k, v in d.items() if k not in ("policy", "loop_round_trip")}
same = strip(loop["c"]) == strip(loop["pil"]) == strip(loop["golden"])
rt = loop["pil"]["loop_round_trip"]
print(f"\nC in the loop, 100 episodes: host C, qemu PIL and torch golden statistics identical: {same}; "
      f"PIL round trip per exchange ({rt['rows_per_exchange']} controllers) mean {rt['mean_ms']:.2f} ms, "
      f"max {rt['max_ms']:.2f} ms; {rt['over_deadline']} of {rt['exchanges']} exchanges over the "
      f"{rt['deadline_ms']:g} ms deadline (qemu on this machine, not a real-time target)")
print("""
success: the episode touched down with every Table I terminal tolerance met (|x|, |z| <= 5 m;
  |vx|, |vz| <= 1 m/s; -1 <= vy <= 0 m/s; pitch within 3 deg of vertical, |yaw| <= 3 deg;
  |pitch rate|, |yaw rate| <= 1.5 deg/s). The paper reports 8 % for its PID baseline.
landing: touchdown at any speed (the base reached the ground), whether or not the tolerances were met.
satisfaction (per constraint, within landings): the fraction of landings within that Table I tolerance.
p99 error (per constraint, within landings): the 99th percentile of |state - target| at touchdown, in
  the constraint's unit (vy: the touchdown speed |vy|).
The exported network is the shipped policy (policies/shipped.pt, an alias of
  policies/ppo-rajs-braking-copy-ppo-60m-std-up-gains-long-s0.pt): runs/c is the C that flies it, its input
  features (position integral, disturbance estimate, near-field terms, the braking guide's own state) computed
  in the step function, checked bit for bit against its torch golden reference in the loop above.
shipped policy: a DAgger copy of the braking-aware guide with the guide's state as input, then 60 M plant
  steps of PPO on whole flights from it, then 40 M more with the exploration std at 0.25 and each episode's
  gimbal gain drawn U(0.65, 1.35); one command from scratch, about 1 h 40 min of a 2-core machine:
  rajs-train --recipe recipes/ppo-rajs-braking-copy-ppo-60m-std-up-gains-long.toml --seed 0 --out RUN.
  98.1 % of 10,000 held-out starts (seed 2 of the starts: 98.1 %; paper 97.4 %), 91.5 % with the gimbal
  at 70 % of its deflection (docs/experiments/41). The 60 M stage alone
  (recipes/ppo-rajs-braking-copy-ppo-60m.toml, policies/ppo-rajs-braking-copy-ppo-60m-s0.pt, shipped until
  2026-12-25): 97.8 % (training seeds 1 and 2: 98.1 / 97.7 %, docs/experiments/31); mean F2 ten times
  PPO-RAJS-S's. With 30 M steps of PPO (recipes/ppo-rajs-braking-copy-ppo.toml, 25 minutes) training seeds
  0 / 1 / 2 land 96.9 / 97.1 / 96.9 % (docs/experiments/29-guide-state-in-c.md, 30-longer-and-robust-ppo.md).
braking-aware guide: the classical peer (sim/guide.py), 94.9 % alone on the same starts.
PPO-RAJS-S: a cascade (PPO-RAJS with the PID guide; PPO-RAJS-S generation 1 with that policy as guide;
  generation 2 with generation 1 as guide and half its training episodes in 10-15 m/s of wind;
  generation 4, generation 2 with a loss on the step-to-step change of its increments within 300 m of
  the pad), 424.4 M plant steps; the file is the mean network of generation 4's 15 checkpoints
  (python -m train.average): 95.9 % of 10,000 held-out starts at mean F2 0.46x PPO-RAJS's;
  rajs-train --recipe recipes/ppo-rajs-s.toml --seed 0 --out RUN (docs/training.md, "Reproduce a result").
PPO-RAJS: the cascade's first stage and guide (about 30 %).
Files: statistics runs/baseline.json, runs/baseline_no_wind.json, runs/baseline_ff.json, runs/ppo_rajs.json, runs/ppo_rajs_s.json,
  runs/guide.json, runs/shipped.json, runs/c_loop.json, runs/pil_loop.json, runs/golden_loop.json;
  ONNX runs/shipped.onnx; C runs/c/ (with rajs_policy_manifest.json); build runs/embedded_c_build/.""")
EOF
