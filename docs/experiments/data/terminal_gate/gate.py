"""Experiment 37 (f): the braking guide with another terminal gate (the descent profile's last segment, from
gate_altitude_m at gate_vy_mps to the touchdown speed), flown on evaluation/montecarlo.py's rows.

    python docs/experiments/data/terminal_gate/gate.py EPISODES SEED '{}' '{"gate_altitude_m": 2.0, "gate_vy_mps": -1.0}'

Per variant: success and the share of flights out of propellant on the nominal plant, with the position sensor
biased −3σ and +3σ (±0.9 m on every axis) and with every dispersion drawn together (the Monte Carlo's rows).
"""
import json
import sys

from evaluation.montecarlo import rows
from sim.evaluate import run_episodes
from sim.guide import BrakingGuide, GuideGains

ROWS = ("nominal", "position_bias_m-3", "position_bias_m+3", "all")

if __name__ == "__main__":
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    table = {r.name: r.config for r in rows()}
    for spec in sys.argv[3:]:
        kw = json.loads(spec)
        out = []
        for name in ROWS:
            res = run_episodes(table[name], lambda c, k: BrakingGuide(c, k, GuideGains(**kw)), n, seed)
            out.append(f"{name} {res['success'].mean():.4f} (out of propellant {(res['reason'] == 2).mean():.3f})")
        print(f"{spec}: " + " | ".join(out), flush=True)
