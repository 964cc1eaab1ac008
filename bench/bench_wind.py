"""What the mean wind does to the PID baseline: success, touchdown displacement and the aerodynamic push.

    python bench/bench_wind.py [--episodes 5000] [--seed 0] [--speeds 0 5 10 15 30] [--profile-episodes 1000]

Paired episodes: every wind speed flies the same episodes (seed, 0..N−1) — the same initial states and
the same wind heading per episode (the heading is its own random stream) — with the wind speed fixed
at w (`PlantConfig().replace(wind={"speed_min_mps": w, "speed_max_mps": w})`, constant with height,
no shear or turbulence, as the plant's default), flown by the plant's built-in baseline through
`sim.evaluate.run_episodes(..., baseline_factory, ...)` (what `rajs-eval --policy baseline` flies).

Per wind speed it reports:
  * success and landing rates, and the paired success flips against w = 0 (lost / gained);
  * touchdown displacement: |Δ(x, z)| of the terminal base position against the same episode at w = 0
    (episodes landed in both), median and p90, and the median of its downwind component;
  * the horizontal aerodynamic acceleration the wind causes along the baseline's own trajectories, by
    altitude band (median and p90 over control steps), on the first `--profile-episodes` episodes.

Method for the last: the episodes are flown again with the wind on (same calls as run_episodes), and
at every control step, for every running episode, the plant's own force model is evaluated twice at
the current state (`RocketCore._derivatives`): with the episode's wind, and with the wind set to zero.
Thrust, gravity and gimbals are the same in both, so the difference of the horizontal (world x, z)
accelerations is exactly what the wind's change of the air-relative velocity does to the aerodynamic
force at that state (axial and normal force together), divided by the mass. Its double integral over
the rest of the flight, Σ_k Δa_k (T − t_k − Δt/2) Δt, is also reported ("uncorrected drift"): how far that
push alone would carry the touchdown point if nothing reacted to it (first order: the push is taken
along the trajectory actually flown).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import baseline_factory, run_episodes

BANDS_M = ((0, 50), (50, 200), (200, 500), (500, 1000), (1000, 1500), (1500, 2100))


def wind_config(speed: float) -> PlantConfig:
    return PlantConfig().replace(wind={"speed_min_mps": float(speed), "speed_max_mps": float(speed)})


def wind_push_profile(config: PlantConfig, episodes: int, seed: int, batch_size: int = 4096):
    """Fly the baseline with the wind on; per control step the wind's horizontal aerodynamic acceleration
    (m/s², world x and z), the base altitude (m), and per episode the first-order uncorrected drift (m)."""
    alt, push, drift = [], [], []
    dt = config.timing.control_period_s
    for start in range(0, episodes, batch_size):
        n = min(batch_size, episodes - start)
        core = RocketCore(config, n)
        obs = core.reset(seed, np.arange(start, start + n))
        builtin, zeros = np.ones(n, dtype=bool), np.zeros((n, 4))
        steps_a, steps_t, steps_alt, steps_live = [], [], [], []
        while not core.done.all():
            live = ~core.done
            ctx = core._substep_context(core.delta, core.thrust_centre, core.thrust_outer)
            d_wind, _ = core._derivatives(core.Y, ctx)
            wx, wz = core.p.wind_x_mps.copy(), core.p.wind_z_mps.copy()
            core.p.wind_x_mps[:] = 0.0
            core.p.wind_z_mps[:] = 0.0
            d_calm, _ = core._derivatives(core.Y, ctx)
            core.p.wind_x_mps[:], core.p.wind_z_mps[:] = wx, wz
            steps_a.append(np.stack([d_wind[3] - d_calm[3], d_wind[5] - d_calm[5]], axis=1))
            steps_t.append(core.time_s.copy())
            steps_alt.append(obs[:, 1].copy())
            steps_live.append(live)
            obs, *_ = core.step(zeros, use_baseline=builtin)
        a = np.stack(steps_a)                  # (T, n, 2)
        t = np.stack(steps_t)                  # (T, n)
        live = np.stack(steps_live)
        t_end = core.time_s                    # episode end times
        w = np.where(live, (t_end[None, :] - t - 0.5 * dt) * dt, 0.0)   # a held over [t, t + dt]
        drift.append(np.hypot((a[..., 0] * w).sum(0), (a[..., 1] * w).sum(0)))
        alt.append(np.stack(steps_alt)[live])
        push.append(np.hypot(a[..., 0], a[..., 1])[live])
    return np.concatenate(alt), np.concatenate(push), np.concatenate(drift)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5000, help="paired episodes per wind speed (default 5000)")
    ap.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.0, 5.0, 10.0, 15.0, 30.0],
                    help="fixed wind speeds, m/s (default 0 5 10 15 30; 0 is the pairing reference)")
    ap.add_argument("--profile-episodes", type=int, default=1000,
                    help="episodes for the aerodynamic-push profile (default 1000; 0 skips it)")
    a = ap.parse_args()
    speeds = sorted(set([0.0] + a.speeds))
    t0 = time.perf_counter()
    res = {w: run_episodes(wind_config(w), baseline_factory, a.episodes, a.seed) for w in speeds}
    probe = RocketCore(wind_config(1.0), a.episodes)
    probe.reset(a.seed, np.arange(a.episodes))
    heading = probe.wind_mps                   # unit vectors (speed 1): the per-episode wind direction
    ref = res[0.0]
    print(f"PID baseline, {a.episodes} paired episodes, seed {a.seed}, wind speed fixed, heading per episode")
    print(f"{'wind m/s':>8} {'success':>8} {'landed':>7} {'lost/gained vs 0':>17} "
          f"{'|Δr| median m':>14} {'p90 m':>8} {'downwind median m':>18}")
    for w in speeds:
        r = res[w]
        both = ref["landed"] & r["landed"]
        dr = r["terminal_obs"][both][:, [0, 2]] - ref["terminal_obs"][both][:, [0, 2]]
        mag = np.hypot(dr[:, 0], dr[:, 1])
        down = (dr * heading[both]).sum(1)
        lost = int((ref["success"] & ~r["success"]).sum())
        gained = int((~ref["success"] & r["success"]).sum())
        print(f"{w:>8.1f} {r['success'].mean():>8.4f} {r['landed'].mean():>7.3f} {f'{lost} / {gained}':>17} "
              f"{np.median(mag):>14.2f} {np.percentile(mag, 90):>8.2f} {np.median(down):>18.2f}", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")
    if a.profile_episodes <= 0:
        return
    m = min(a.profile_episodes, a.episodes)
    print(f"\nwind's horizontal aerodynamic acceleration along the baseline's trajectories, m/s² "
          f"(median / p90 over control steps; first {m} episodes), and the uncorrected drift it implies")
    print(f"{'wind m/s':>8} " + " ".join(f"{f'{lo}-{hi} m':>14}" for lo, hi in BANDS_M)
          + f" {'drift median m':>15} {'p90':>7}")
    for w in speeds:
        if w == 0.0:
            continue
        alt, push, drift = wind_push_profile(wind_config(w), m, a.seed)
        cells = []
        for lo, hi in BANDS_M:
            sel = (alt >= lo) & (alt < hi)
            cells.append(f"{np.median(push[sel]):.2f} / {np.percentile(push[sel], 90):.2f}" if sel.any() else "-")
        print(f"{w:>8.1f} " + " ".join(f"{c:>14}" for c in cells)
              + f" {np.median(drift):>15.1f} {np.percentile(drift, 90):>7.1f}", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
