"""Experiment 37 (b), throwaway prototype: the braking guide with its descent profile slowed (speed × s, s =
(time to go / divert time)^power clipped to [s_min, 1]) while the lateral divert needs more time than the profile
gives (a bang-bang divert at a_div m/s² from the centre of mass's distance and closing speed).

    python docs/experiments/data/far_guide/stretch.py EPISODES SEED '{"a_div": 4.0}' ...

Each JSON argument is one variant's keyword arguments; prints the success, by |r0| bin, the endings (1 landed,
2 propellant exhausted) and the median flight time and propellant left."""
import sys, json, numpy as np
from sim.config import PlantConfig
from sim.guide import BrakingGuide, GuideGains
from sim.evaluate import run_episodes

class Stretch(BrakingGuide):
    def __init__(self, config, n, a_div=4.0, s_min=0.6, power=1.0, margin=1.0, gains=None, only_stage2=False):
        super().__init__(config, n, gains)
        self.a_div, self.s_min, self.power, self.margin, self.only2 = a_div, s_min, power, margin, only_stage2
        self.s = np.ones(n)
    def reset(self, env_indices=None):
        super().reset(env_indices)
        if hasattr(self, 's'):
            if env_indices is None: self.s[:] = 1.0
            else: self.s[env_indices] = 1.0
    def compact(self, keep):
        super().compact(keep); self.s = self.s[keep]
    def vy_reference(self, y_m):
        vy, a = super().vy_reference(y_m)
        s = getattr(self, '_s_now', None)
        if s is None or s.shape != vy.shape: return vy, a
        return vy * s, a * s * s
    def time_to_go(self, y_m):
        t = super().time_to_go(y_m)
        s = getattr(self, '_s_now', None)
        if s is None or s.shape != t.shape: return t
        return t / s
    def act(self, obs, wind=None):
        m_hat = self.mass_kg
        lat = self.lateral_state(obs, m_hat)
        x, z, vx, vz = lat[:, 0], lat[:, 2], lat[:, 3], lat[:, 5]
        d = np.hypot(x, z)
        v_in = -(x * vx + z * vz) / np.maximum(d, 1e-9)     # speed towards the pad
        a = self.a_div
        # bang-bang time from (d, v_in) to rest at the pad; overshoot case: stop then come back
        stop = v_in * np.abs(v_in) / (2 * a)
        rem = d - stop
        vp = np.sqrt(np.maximum(v_in ** 2 / 2 + a * d, 0.0))
        t_div = np.where(rem >= 0, (2 * vp - v_in) / a, (v_in + 2 * np.sqrt(np.maximum(v_in ** 2 / 2 - a * d, 0.0))) / a)
        self._s_now = None
        t_go = BrakingGuide.time_to_go(self, obs[:, 1])
        s = np.clip((t_go / np.maximum(self.margin * t_div, 1e-6)) ** self.power, self.s_min, 1.0)
        if self.only2:
            s = np.where(self.stage2 | (obs[:, 4] >= self._v_sw), s, 1.0)
        self._s_now = s
        return super().act(obs, wind)

if __name__ == '__main__':
    cfg = PlantConfig()
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        kw = json.loads(spec)
        res = run_episodes(cfg, lambda c, k: Stretch(c, k, **kw), n, seed)
        r0 = np.hypot(res['initial_obs'][:, 0], res['initial_obs'][:, 2])
        ok = res['success']
        bins = [ok[(r0 >= lo) & (r0 < hi)].mean() for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
        u, c = np.unique(res['reason'], return_counts=True)
        print(f"{spec:55s} {ok.mean():.4f} bins " + " ".join(f"{b:.3f}" for b in bins), dict(zip(u.tolist(), c.tolist())),
              f"t {np.median(res['time_s']):.1f} prop {np.median(res['terminal_mass_kg'] - 40000):.0f}", flush=True)
