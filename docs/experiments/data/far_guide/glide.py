"""Experiment 37 (b), throwaway prototype (the first form of far_guide.py): for a divert that needs more than
1/margin of the profile's time to go (or on every flight with "always"), a higher engine switch (three engines at
a1 to the switch speed) and a one-engine glide at a_g down to v_b before the guide's own final brake.

    python docs/experiments/data/far_guide/glide.py 2000 1 '{"always": true}' '{"margin": 1.0, "a_g": 2.0, "a1": 33}'
"""
import sys, json, numpy as np
from sim.config import PlantConfig
from sim.guide import BrakingGuide, GuideGains
from sim.evaluate import run_episodes

class Glide(BrakingGuide):
    def __init__(self, config, n, a_div=4.0, v_b=30.0, a_g=1.5, margin=1.0, a1=None, always=False, gains=None):
        super().__init__(config, n, gains)
        g = self.gains
        self.a_div, self.margin, self.always = a_div, margin, always
        self.v_b, self.a_g = v_b, a_g
        self.a1 = a1 if a1 is not None else g.a1_ref_mps2
        vg = abs(g.gate_vy_mps)
        self.h_b = g.gate_altitude_m + (v_b ** 2 - vg ** 2) / (2 * g.a2_ref_mps2)
        self.y_sw2 = self.h_b + (self._v_sw ** 2 - v_b ** 2) / (2 * a_g)
        self.far = np.zeros(n, bool); self.fresh = np.ones(n, bool)
    def reset(self, env_indices=None):
        super().reset(env_indices)
        if hasattr(self, 'far'):
            idx = slice(None) if env_indices is None else env_indices
            self.far[idx] = False; self.fresh[idx] = True
    def compact(self, keep):
        super().compact(keep); self.far = self.far[keep]; self.fresh = self.fresh[keep]
    def _glide_ref(self, y):
        g = self.gains
        h = np.maximum(y, 0.0); vg, vtd = abs(g.gate_vy_mps), abs(g.touchdown_vy_mps)
        k_gate = (vg - vtd) / g.gate_altitude_m
        final = vtd + k_gate * h
        low = np.sqrt(vg ** 2 + 2 * g.a2_ref_mps2 * np.maximum(h - g.gate_altitude_m, 0))
        glide = np.sqrt(self.v_b ** 2 + 2 * self.a_g * np.maximum(h - self.h_b, 0))
        high = np.sqrt(self._v_sw ** 2 + 2 * self.a1 * np.maximum(h - self.y_sw2, 0))
        speed = np.where(h > self.y_sw2, high, np.where(h > self.h_b, glide, np.where(h > g.gate_altitude_m, low, final)))
        dec = np.where(h > self.y_sw2, self.a1, np.where(h > self.h_b, self.a_g, np.where(h > g.gate_altitude_m, g.a2_ref_mps2, k_gate * final)))
        t_final = np.log((vtd + k_gate * np.minimum(h, g.gate_altitude_m)) / vtd) / k_gate
        v_low = np.sqrt(vg ** 2 + 2 * g.a2_ref_mps2 * np.clip(h - g.gate_altitude_m, 0, self.h_b - g.gate_altitude_m))
        v_gl = np.sqrt(self.v_b ** 2 + 2 * self.a_g * np.clip(h - self.h_b, 0, self.y_sw2 - self.h_b))
        ttg = t_final + (v_low - vg) / g.a2_ref_mps2 + (v_gl - self.v_b) / self.a_g + (high - abs(self._v_sw)) / self.a1
        return -speed, dec, ttg
    def vy_reference(self, y_m):
        vy, a = super().vy_reference(y_m)
        if self.far.shape != vy.shape or not self.far.any(): return vy, a
        v2, a2, _ = self._glide_ref(y_m)
        return np.where(self.far, v2, vy), np.where(self.far, a2, a)
    def time_to_go(self, y_m):
        t = super().time_to_go(y_m)
        if self.far.shape != t.shape or not self.far.any(): return t
        return np.where(self.far, self._glide_ref(y_m)[2], t)
    def act(self, obs, wind=None):
        if self.fresh.any():
            lat = self.lateral_state(obs, self.mass_kg)
            x, z, vx, vz = lat[:, 0], lat[:, 2], lat[:, 3], lat[:, 5]
            d = np.hypot(x, z); v_in = -(x * vx + z * vz) / np.maximum(d, 1e-9); a = self.a_div
            vp = np.sqrt(np.maximum(v_in ** 2 / 2 + a * d, 0.0))
            t_div = (2 * vp - v_in) / a
            t_go = BrakingGuide.time_to_go(self, obs[:, 1])
            far = (t_div * self.margin > t_go) | self.always
            self.far = np.where(self.fresh, far, self.far); self.fresh[:] = False
        return super().act(obs, wind)

if __name__ == '__main__':
    cfg = PlantConfig()
    n, seed = int(sys.argv[1]), int(sys.argv[2])
    for spec in sys.argv[3:]:
        kw = json.loads(spec)
        res = run_episodes(cfg, lambda c, k: Glide(c, k, **kw), n, seed)
        r0 = np.hypot(res['initial_obs'][:, 0], res['initial_obs'][:, 2])
        ok = res['success']
        bins = [ok[(r0 >= lo) & (r0 < hi)].mean() for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
        u, c = np.unique(res['reason'], return_counts=True)
        print(f"{spec:60s} {ok.mean():.4f} bins " + " ".join(f"{b:.3f}" for b in bins), dict(zip(u.tolist(), c.tolist())),
              f"t {np.median(res['time_s']):.1f} prop {np.median(res['terminal_mass_kg'] - 40000):.0f}", flush=True)
