"""The figures of `rajs-eval --plots DIR` (PNG, matplotlib, each written atomically).

- trajectories.png: 100 trajectories in the z–y and x–y planes, green if successful (paper Fig. 5);
- actions.png (with --compare): the commands of two controllers from one common initial state (Fig. 6);
- terminal_errors.png: per constrained state, the histogram of the terminal error within landings
  (from the streamed statistics' log-bucketed counts) with the Table I tolerance marked;
- success_by_start.png: success rate with 95 % Wilson intervals over bins of Table I's initial states
  (horizontal distance |r0| from the pad, and the direction of the horizontal velocity against the
  bearing to the pad) and of the unobserved wind's speed, so a user sees where a controller fails;
- touchdown_dispersion.png: touchdown x–z of every landing, by wind band, with each band's 3σ ellipse
  (the covariance of its landings within 4 tolerances of the pad; the gross misses beyond are counted) and
  the ±5 m tolerance box;
- propellant.png: propellant used and left at touchdown, beside the minimum-fuel plans of an optimal-control
  study with this plant's limits (median margin 1.97 t, p10 0.87 t: docs/plant.md);
- time_histories.png: throttle, thrust tilt, angle of attack and q·α against time before the end of the
  flight: median, 1–99 % band and five sample flights;
- success_vs_wind.png: success against the mean wind, 0–25 m/s, flown on episodes whose wind is drawn
  U(0, 25) (the plant draws U(0, 15): the right of the figure is outside the training envelope), its
  bins also as success_vs_wind.json;
- flight_summary.json: the numbers behind the dispersion, propellant and time-history figures (3σ ellipses,
  touchdown radius, propellant medians, per-flight largest tilt and q·α).

The last four fly their own `figure_episodes` episodes of the same seed (ids 0..), recorded step by step.
"""

from __future__ import annotations

import json
import os

import numpy as np

from sim.atomic import atomic_write
from sim.config import PlantConfig
from sim.core import RocketCore
from sim.evaluate import PolicyFactory, fly_closing
from .trajectories import plot as plot_trajectories
from .trajectories import record
from sim.stats import EvalStats, bin_label, wilson_interval
from sim.terminal import ACTION_NAMES, CONSTRAINED_NAMES, Reason, targets_and_ranges

UNITS = {"x": "m", "z": "m", "vx": "m/s", "vy": "m/s", "vz": "m/s", "pitch": "deg", "yaw": "deg",
         "pitch_rate": "deg/s", "yaw_rate": "deg/s"}
FILES = ("trajectories.png", "terminal_errors.png", "success_by_start.png", "touchdown_dispersion.png",
         "propellant.png", "time_histories.png", "success_vs_wind.png")
WIND_BANDS_MPS = (0.0, 5.0, 10.0, 15.0)
NEAR_FACTOR = 4.0          # the dispersion ellipses use the landings within 4 tolerances of the pad
MARGIN_STUDY_T = {"median": 1.97, "p10": 0.87}   # minimum-fuel plans, docs/plant.md


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path: str) -> None:
    plt = _pyplot()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110), suffix=".png")
    finally:
        plt.close(fig)


def terminal_errors(stats: EvalStats, config: PlantConfig, title: str, path: str) -> None:
    plt = _pyplot()
    _, ranges = targets_and_ranges(config.terminal)
    tol = dict(zip(CONSTRAINED_NAMES, ranges))
    tol["vy"] = -config.terminal.vy_min_mps             # touchdown speed |vy| against its 1 m/s tolerance
    fig, axes = plt.subplots(3, 3, figsize=(12, 9))
    for ax, name in zip(axes.ravel(), CONSTRAINED_NAMES):
        values, counts = stats.errors[name].edges_and_counts()
        if counts.size:
            v = np.maximum(values, 1e-6)
            bins = np.logspace(-4, max(np.log10(v.max()) + 0.1, np.log10(tol[name]) + 1), 50)
            ax.hist(np.clip(v, bins[0], bins[-1]), bins=bins, weights=counts, color="tab:blue", alpha=0.8)
            ax.set_xscale("log")
        ax.axvline(tol[name], color="tab:red", lw=1.5, label=f"tolerance {tol[name]:g} {UNITS[name]}")
        sat = stats.satisfied[name] / stats.landings if stats.landings else float("nan")
        ax.set_title(f"{name}: {sat:.1%} within tolerance", fontsize=10)
        ax.set_xlabel(f"|error| at touchdown [{UNITS[name]}]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: terminal errors of {stats.landings} landings")
    fig.tight_layout()
    _save(fig, path)


def success_by_start(stats: EvalStats, title: str, path: str) -> None:
    plt = _pyplot()
    d = stats.to_dict()["by_start"]
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.5))
    for ax, key, label in ((axes[0], "radius", "initial horizontal distance |r0| [m]"),
                           (axes[1], "direction", "initial horizontal velocity vs bearing to the pad [deg]"),
                           (axes[2], "wind", "mean wind speed (unobserved) [m/s]")):
        rows = [r for r in d[key] if r["episodes"]]
        if key in ("radius", "wind"):
            lim = "r0_m" if key == "radius" else "wind_mps"
            names = [bin_label(r, lim) for r in rows]
        else:
            names = [f"{0.5 * sum(r['angle_deg']):.0f}" for r in rows]
        p = np.array([r["success_rate"] for r in rows])
        lo = np.array([r["success_rate_ci95"][0] for r in rows])
        hi = np.array([r["success_rate_ci95"][1] for r in rows])
        ax.bar(range(len(rows)), p, yerr=[p - lo, hi - p], color="tab:green", alpha=0.8, capsize=3)
        for i, r in enumerate(rows):
            ax.text(i, min(1.0, hi[i]) + 0.01, str(r["episodes"]), ha="center", fontsize=7)
        ax.set_xticks(range(len(rows)), names, fontsize=8)
        ax.set_ylim(0, 1.08)
        ax.set_xlabel(label)
        ax.set_ylabel("success rate (95 % Wilson interval; episodes above)")
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(f"{title}: success over Table I's initial states and the wind")
    fig.tight_layout()
    _save(fig, path)


def compare_actions(config: PlantConfig, policies: list[tuple[str, PolicyFactory]], seed: int, episode: int,
                    path: str) -> None:
    """The applied commands of each controller flying episode (seed, episode) (paper Fig. 6)."""
    plt = _pyplot()
    dt = config.timing.control_period_s
    fig, axes = plt.subplots(len(ACTION_NAMES), 1, figsize=(9, 9), sharex=True)
    for label, factory in policies:
        core = RocketCore(config, 1)
        core.reset(seed, np.array([episode]))
        acts: list[np.ndarray] = []
        fly_closing(core, factory(config, 1), lambda a: acts.append(a[0].copy()))
        a = np.array(acts)
        ok = bool(core.episode_results(np.arange(1))["success"][0])
        t = dt * np.arange(1, len(a) + 1)
        for k, ax in enumerate(axes):
            ax.plot(t, a[:, k], lw=1.0, label=f"{label} ({'success' if ok else 'failure'})")
    for ax, name in zip(axes, ACTION_NAMES):
        ax.set_ylabel(name)
        ax.set_ylim(-1.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"applied commands from one initial state (seed {seed}, episode {episode})")
    fig.tight_layout()
    _save(fig, path)


def record_flights(config: PlantConfig, factory: PolicyFactory, episodes: int, seed: int) -> dict:
    """Fly episodes 0..N−1 of `seed` recording RocketCore.flight_quantities() every control period: (T, N)
    arrays (NaN after an episode's end), each episode's steps and its end results."""
    core = RocketCore(config, episodes)
    core.reset(seed, np.arange(episodes))
    initial_mass = core.Y[13].copy()
    wind = core.wind_mps.copy()
    frames: list[dict] = []

    def on_step(_: np.ndarray) -> None:
        q = core.flight_quantities()
        running = ~core.done
        frames.append({k: np.where(running, v, np.nan) for k, v in q.items()})

    fly_closing(core, factory(config, episodes), on_step)
    res = core.episode_results(np.arange(episodes))
    res.update(initial_mass_kg=initial_mass, wind_mps=wind, steps=core.steps.copy())
    res["series"] = {k: np.array([f[k] for f in frames]) for k in frames[0]} if frames else {}
    return res


def band_ellipses(res: dict, config: PlantConfig) -> list[dict]:
    """Per wind band (WIND_BANDS_MPS, the last open-ended): its landings, the 3σ ellipse of those within
    NEAR_FACTOR tolerances of the pad (centre (z, x), semi-axes and their directions; None under 3 such
    landings) and how many landed beyond. A few gross misses (tens of metres away) would otherwise set the
    covariance alone."""
    landed = res["landed"]
    x, z = res["terminal_obs"][:, 0], res["terminal_obs"][:, 2]
    speed = np.hypot(res["wind_mps"][:, 0], res["wind_mps"][:, 1])
    radius = NEAR_FACTOR * max(config.terminal.x_m, config.terminal.z_m)
    edges = (*WIND_BANDS_MPS[:-1], np.inf)
    out = []
    for lo, hi in zip(edges, edges[1:]):
        m = landed & (speed >= lo) & (speed < hi)
        near = m & (np.hypot(x, z) <= radius)
        band = {"wind_mps": [float(lo), float(hi) if np.isfinite(hi) else None], "landings": int(m.sum()),
                "beyond_m": radius, "beyond": int(m.sum() - near.sum()), "ellipse": None}
        if near.sum() >= 3:
            pts = np.stack([z[near], x[near]])
            w, v = np.linalg.eigh(np.cov(pts))
            band["ellipse"] = {"centre_zx_m": pts.mean(axis=1).tolist(),
                               "semi_axes_3sigma_m": (3.0 * np.sqrt(np.maximum(w, 0.0))).tolist(),
                               "axes": v.T.tolist()}
        out.append(band)
    return out


def touchdown_dispersion(res: dict, config: PlantConfig, title: str, path: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.8, 6.4))
    landed = res["landed"]
    x, z = res["terminal_obs"][:, 0], res["terminal_obs"][:, 2]
    speed = np.hypot(res["wind_mps"][:, 0], res["wind_mps"][:, 1])
    tol_x, tol_z = config.terminal.x_m, config.terminal.z_m
    ax.add_patch(plt.Rectangle((-tol_z, -tol_x), 2 * tol_z, 2 * tol_x, fill=False, ec="k", lw=1.2,
                               label=f"tolerance ±{tol_x:g} m"))
    t = np.linspace(0, 2 * np.pi, 200)
    for band, color in zip(band_ellipses(res, config), ("tab:blue", "tab:orange", "tab:red")):
        lo, hi = band["wind_mps"]
        m = landed & (speed >= lo) & (speed < (np.inf if hi is None else hi))
        name = f"wind {lo:g}-{hi:g} m/s" if hi is not None else f"wind ≥ {lo:g} m/s"
        axes_txt = ""
        e = band["ellipse"]
        if e is not None:
            semi, v, mean = np.array(e["semi_axes_3sigma_m"]), np.array(e["axes"]).T, e["centre_zx_m"]
            ell = v @ (semi[:, None] * np.stack([np.cos(t), np.sin(t)]))
            ax.plot(mean[0] + ell[0], mean[1] + ell[1], color=color, lw=1.5)
            axes_txt = f", 3σ {semi[1]:.1f} × {semi[0]:.1f} m" + (
                f"; {band['beyond']} beyond {band['beyond_m']:g} m" if band["beyond"] else "")
        ax.scatter(z[m], x[m], s=5, alpha=0.5, color=color, label=f"{name} ({m.sum()} landings{axes_txt})")
    ax.set_xlabel("touchdown z [m]")
    ax.set_ylabel("touchdown x [m]")
    lim = max(3 * tol_x, float(np.nanpercentile(np.abs(np.r_[x[landed], z[landed]]), 99)) if landed.any() else 0)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(f"{title}: touchdown points, 3σ ellipse per wind band (landings within "
                 f"{NEAR_FACTOR * max(tol_x, tol_z):g} m)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def flight_summary(res: dict, config: PlantConfig) -> dict:
    """The figures' numbers for a report (flight_summary.json): the touchdown ellipses per wind band and
    the touchdown radius quantiles, propellant used and left (median, landings) and fuel exhaustions, and
    per flight the largest thrust tilt and q·α (median and p99 over the flights) and the touchdown
    throttle (median)."""
    landed = res["landed"]
    n = int(landed.size)

    def q(v: np.ndarray, p: float) -> float | None:
        v = v[np.isfinite(v)]
        return float(np.percentile(v, p)) if v.size else None

    r = np.hypot(res["terminal_obs"][:, 0], res["terminal_obs"][:, 2])[landed]
    used = (res["initial_mass_kg"] - res["terminal_mass_kg"]) / 1000.0
    left = (res["terminal_mass_kg"] - config.vehicle.dry_mass_kg) / 1000.0
    out: dict = {"episodes": n, "landings": int(landed.sum()), "wind_bands": band_ellipses(res, config),
                 "touchdown_radius_m": {"median": q(r, 50), "p99": q(r, 99)},
                 "propellant_t": {"used_median": q(used[landed], 50), "left_median": q(left[landed], 50),
                                  "fuel_exhausted": int((res["reason"] == Reason.FUEL_EXHAUSTION).sum())}}
    series = res.get("series") or {}
    with np.errstate(all="ignore"):
        for key, scale, name in (("thrust_tilt_deg", 1.0, "max_thrust_tilt_deg"),
                                 ("q_alpha_pa_deg", 1e-3, "max_q_alpha_kpa_deg")):
            if key in series and series[key].size:
                peak = np.nanmax(np.where(np.isfinite(series[key]), series[key], -np.inf), axis=0) * scale
                peak = np.where(np.isfinite(peak), peak, np.nan)
                out[name] = {"median": q(peak, 50), "p99": q(peak, 99)}
        if "throttle" in series and series["throttle"].size:
            th = series["throttle"]
            ok = np.isfinite(th)
            at = th.shape[0] - 1 - np.argmax(ok[::-1], axis=0)           # each flight's last recorded period
            last = np.where(ok.any(axis=0), th[at, np.arange(th.shape[1])], np.nan)
            out["touchdown_throttle_median"] = q(last[landed], 50)
    return out


def propellant(res: dict, config: PlantConfig, title: str, path: str) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    landed, ok = res["landed"], res["success"]
    used = (res["initial_mass_kg"] - res["terminal_mass_kg"]) / 1000.0
    left = (res["terminal_mass_kg"] - config.vehicle.dry_mass_kg) / 1000.0
    for ax, v, label in ((axes[0], used, "propellant used [t]"), (axes[1], left, "propellant left at the end [t]")):
        bins = np.linspace(np.nanmin(v) if v.size else 0, np.nanmax(v) if v.size else 1, 40)
        ax.hist([v[ok], v[landed & ~ok]], bins=bins, stacked=True, color=["tab:green", "tab:red"], alpha=0.8,
                label=["successful", "landed, a tolerance missed"])
        ax.set_xlabel(label)
        ax.set_ylabel("episodes")
        ax.grid(alpha=0.3)
    for name, val in MARGIN_STUDY_T.items():
        axes[1].axvline(val, color="k", ls="--" if name == "median" else ":",
                        label=f"minimum-fuel plans, {name} margin {val:g} t")
    fuel = int((res["reason"] == Reason.FUEL_EXHAUSTION).sum())
    axes[0].set_title(f"median used {np.nanmedian(used[landed]) if landed.any() else float('nan'):.2f} t "
                      f"(landings); fuel exhausted in {fuel} of {used.size}", fontsize=10)
    axes[1].set_title(f"median left {np.nanmedian(left[landed]) if landed.any() else float('nan'):.2f} t "
                      "(landings)", fontsize=10)
    for ax in axes:
        ax.legend(fontsize=7)
    fig.suptitle(f"{title}: propellant")
    fig.tight_layout()
    _save(fig, path)


def time_histories(res: dict, config: PlantConfig, title: str, path: str, samples: int = 5) -> None:
    """Each quantity against the time before the episode's end (aligned at touchdown)."""
    plt = _pyplot()
    series = res["series"]
    panels = (("throttle", "centre-engine throttle", 1.0), ("thrust_tilt_deg", "thrust tilt from vertical [deg]", 1.0),
              ("alpha_deg", "angle of attack [deg]", 1.0), ("q_alpha_pa_deg", "q·α [kPa·deg]", 1e-3))
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    dt = config.timing.control_period_s
    steps = res["steps"]
    t_max = int(steps.max()) if steps.size else 0
    for ax, (key, label, scale) in zip(axes.ravel(), panels):
        v = series.get(key)
        if v is None or not t_max:
            continue
        # aligned[j, i]: episode i's value j steps before its end
        aligned = np.full((t_max, v.shape[1]), np.nan)
        for i in range(v.shape[1]):
            k = int(steps[i])
            aligned[:k, i] = v[:k, i][::-1]
        tt = -dt * np.arange(1, t_max + 1)
        have = np.sum(np.isfinite(aligned), axis=1) >= max(3, v.shape[1] // 20)
        with np.errstate(all="ignore"):
            lo, med, hi = (np.nanpercentile(aligned[have], q, axis=1) for q in (1, 50, 99))
        ax.fill_between(tt[have], lo * scale, hi * scale, color="tab:blue", alpha=0.2, label="1–99 %")
        ax.plot(tt[have], med * scale, color="tab:blue", lw=1.5, label="median")
        for i in range(min(samples, v.shape[1])):
            ax.plot(tt, aligned[:, i] * scale, lw=0.6, alpha=0.8, color="tab:gray")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time before the end of the flight [s]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{title}: time histories of {steps.size} flights (gray: {min(samples, steps.size)} samples)")
    fig.tight_layout()
    _save(fig, path)


def success_vs_wind(res: dict, title: str, path: str, trained_max_mps: float) -> list[dict]:
    """The figure; returns its bins (wind range, episodes, success, 95 % interval), also written beside it
    as JSON (same name, .json)."""
    plt = _pyplot()
    speed = np.hypot(res["wind_mps"][:, 0], res["wind_mps"][:, 1])
    edges = np.arange(0.0, 25.0 + 1e-9, 2.5)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    mids, p, lo, hi, n, rows = [], [], [], [], [], []
    for a, b in zip(edges, edges[1:]):
        m = (speed >= a) & (speed < b)
        if not m.any():
            continue
        k = int(res["success"][m].sum())
        ci = wilson_interval(k, int(m.sum()))
        rows.append({"wind_mps": [float(a), float(b)], "episodes": int(m.sum()), "success_rate": k / int(m.sum()),
                     "success_rate_ci95": list(ci)})
        mids.append(0.5 * (a + b))
        p.append(k / m.sum())
        lo.append(ci[0])
        hi.append(ci[1])
        n.append(int(m.sum()))
    p, lo, hi = np.array(p), np.array(lo), np.array(hi)
    ax.errorbar(mids, p, yerr=[p - lo, hi - p], marker="o", capsize=3, color="tab:green")
    for x, y, k in zip(mids, hi, n):
        ax.text(x, min(1.0, y) + 0.02, str(k), ha="center", fontsize=7)
    ax.axvspan(trained_max_mps, 25.0, color="k", alpha=0.07, label=f"beyond the plant's U(0, {trained_max_mps:g}) m/s")
    ax.set_xlim(0, 25)
    ax.set_ylim(0, 1.08)
    ax.set_xlabel("mean wind speed (unobserved) [m/s]")
    ax.set_ylabel("success rate (95 % Wilson; episodes above)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"{title}: success against the wind", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    atomic_write(os.path.splitext(path)[0] + ".json",
                 lambda f: f.write((json.dumps({"title": title, "bins": rows}, indent=2) + "\n").encode()), suffix=".json")
    return rows


def write_all(out_dir: str, config: PlantConfig, stats: EvalStats, label: str, factory: PolicyFactory,
              seed: int, compare: tuple[str, PolicyFactory] | None = None, trajectories: int = 100,
              figure_episodes: int = 1000) -> list[str]:
    """Every figure into out_dir (created); returns the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f) for f in FILES]
    frames, ok, steps = record(config, factory, min(trajectories, stats.n), seed)
    plot_trajectories(frames, ok, steps, f"{label}, seed {seed}", paths[0])
    terminal_errors(stats, config, label, paths[1])
    success_by_start(stats, label, paths[2])
    flights = record_flights(config, factory, figure_episodes, seed)
    touchdown_dispersion(flights, config, label, paths[3])
    propellant(flights, config, label, paths[4])
    time_histories(flights, config, label, paths[5])
    summary = {"title": label, "seed": seed, **flight_summary(flights, config)}
    windy = config.replace(wind={"speed_min_mps": 0.0, "speed_max_mps": 25.0}) if config.wind.enabled else config
    success_vs_wind(record_flights(windy, factory, figure_episodes, seed), label, paths[6],
                    config.wind.speed_max_mps)
    paths.append(os.path.splitext(paths[6])[0] + ".json")
    paths.append(os.path.join(out_dir, "flight_summary.json"))
    atomic_write(paths[-1], lambda f: f.write((json.dumps(summary, indent=2) + "\n").encode()), suffix=".json")
    if compare is not None:
        paths.append(os.path.join(out_dir, "actions.png"))
        compare_actions(config, [(label, factory), compare], seed, 0, paths[-1])
    return paths
