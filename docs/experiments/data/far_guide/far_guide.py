"""Experiment 37 (b), throwaway prototype: the braking guide with a far mode, latched at the first step when a
bang-bang divert at a_div m/s² would need more than 1/margin of the profile's time to go: a higher engine switch
(three engines at a1 down to the switch speed, then one engine gliding at a_g down to v_b, then the guide's own
a2 to the gate) and, in that mode, its own tau_fraction and braking_share. The optimizer's far-start flights
switch at 750-1000 m and fly 31-33 s (bench/landability.py --failures-of); this asks whether a guide can.

    python docs/experiments/data/far_guide/far_guide.py EPISODES GENERATIONS OUT.json     # CMA-ES, seed 1
    python docs/experiments/data/far_guide/far_guide.py eval EPISODES SEED '{"margin": 0.8}' ...

(`pip install cma`, experiment only.) margin = 0 is the shipped guide. evaluate(params) flies one variant."""
import sys, json, numpy as np, time
from sim.config import PlantConfig
from sim.guide import BrakingGuide, GuideGains
from sim.evaluate import run_episodes

DEFAULT = dict(margin=0.7, a_div=4.0, a1=30.0, a_g=2.5, v_b=35.0, tau_f=0.389, share=0.964)

class FarGuide(BrakingGuide):
    def __init__(self, config, n, p=None):
        super().__init__(config, n)
        self.p = dict(DEFAULT, **(p or {}))
        p, g = self.p, self.gains
        vg = abs(g.gate_vy_mps)
        self.h_b = g.gate_altitude_m + (p['v_b'] ** 2 - vg ** 2) / (2 * g.a2_ref_mps2)
        self.y_sw2 = self.h_b + max(self._v_sw ** 2 - p['v_b'] ** 2, 0.0) / (2 * p['a_g'])
        self.far = np.zeros(n, bool); self.fresh = np.ones(n, bool)
    def reset(self, env_indices=None):
        super().reset(env_indices)
        if hasattr(self, 'far'):
            idx = slice(None) if env_indices is None else env_indices
            self.far[idx] = False; self.fresh[idx] = True
    def compact(self, keep):
        super().compact(keep); self.far = self.far[keep]; self.fresh = self.fresh[keep]
    def _glide_ref(self, y):
        g, p = self.gains, self.p
        h = np.maximum(y, 0.0); vg, vtd = abs(g.gate_vy_mps), abs(g.touchdown_vy_mps)
        k_gate = (vg - vtd) / g.gate_altitude_m
        final = vtd + k_gate * h
        low = np.sqrt(vg ** 2 + 2 * g.a2_ref_mps2 * np.maximum(h - g.gate_altitude_m, 0))
        glide = np.sqrt(p['v_b'] ** 2 + 2 * p['a_g'] * np.maximum(h - self.h_b, 0))
        high = np.sqrt(self._v_sw ** 2 + 2 * p['a1'] * np.maximum(h - self.y_sw2, 0))
        speed = np.where(h > self.y_sw2, high, np.where(h > self.h_b, glide, np.where(h > g.gate_altitude_m, low, final)))
        dec = np.where(h > self.y_sw2, p['a1'], np.where(h > self.h_b, p['a_g'], np.where(h > g.gate_altitude_m, g.a2_ref_mps2, k_gate * final)))
        t_final = np.log((vtd + k_gate * np.minimum(h, g.gate_altitude_m)) / vtd) / k_gate
        v_low = np.sqrt(vg ** 2 + 2 * g.a2_ref_mps2 * np.clip(h - g.gate_altitude_m, 0, self.h_b - g.gate_altitude_m))
        v_gl = np.sqrt(p['v_b'] ** 2 + 2 * p['a_g'] * np.clip(h - self.h_b, 0, self.y_sw2 - self.h_b))
        ttg = t_final + (v_low - vg) / g.a2_ref_mps2 + (v_gl - p['v_b']) / p['a_g'] + (high - abs(self._v_sw)) / p['a1']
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
    def lateral_velocity_reference(self, obs, n_axial, stage2):
        g, p = self.gains, self.p
        x, y, z = obs[:, 0], obs[:, 1], obs[:, 2]
        r = np.hypot(x, z)
        tf = np.where(self.far, p['tau_f'], g.tau_fraction) if self.far.shape == r.shape else g.tau_fraction
        sh = np.where(self.far, p['share'], g.braking_share) if self.far.shape == r.shape else g.braking_share
        tau = np.maximum(tf * self.time_to_go(y), g.tau_min_s)
        a_b = np.maximum(sh * self.lateral_acceleration_available(obs, n_axial), g.braking_min_mps2)
        speed = np.minimum(r / tau, np.sqrt(2.0 * a_b * r))
        scale = speed / np.maximum(r, 1e-9)
        return -x * scale, -z * scale
    def act(self, obs, wind=None):
        if self.fresh.any():
            lat = self.lateral_state(obs, self.mass_kg)
            x, z, vx, vz = lat[:, 0], lat[:, 2], lat[:, 3], lat[:, 5]
            d = np.hypot(x, z); v_in = -(x * vx + z * vz) / np.maximum(d, 1e-9); a = self.p['a_div']
            vp = np.sqrt(np.maximum(v_in ** 2 / 2 + a * d, 0.0))
            t_div = (2 * vp - v_in) / a
            t_go = BrakingGuide.time_to_go(self, obs[:, 1])
            far = t_div * self.p['margin'] > t_go
            self.far = np.where(self.fresh, far, self.far); self.fresh[:] = False
        return super().act(obs, wind)

def evaluate(p, n=2000, seed=1, first=0):
    cfg = PlantConfig()
    res = run_episodes(cfg, lambda c, k: FarGuide(c, k, p), n, seed, first_episode=first)
    r0 = np.hypot(res['initial_obs'][:, 0], res['initial_obs'][:, 2])
    ok = res['success']
    bins = [float(ok[(r0 >= lo) & (r0 < hi)].mean()) for lo, hi in ((0, 200), (200, 400), (400, 600), (600, 900))]
    fuel = float((res['reason'] == 2).mean())
    return float(ok.mean()), bins, fuel

NAMES = ['margin', 'a_div', 'a1', 'a_g', 'v_b', 'tau_f', 'share']
def params_of(theta):
    p = {k: DEFAULT[k] * float(np.exp(t)) for k, t in zip(NAMES, theta)}
    p['share'] = min(p['share'], 1.0); p['a1'] = min(p['a1'], 38.0)
    return p

def _job(args):
    theta, n, seed, first = args
    return evaluate(params_of(np.asarray(theta)), n, seed, first)[0]

def _cmaes(argv):
    import cma
    from multiprocessing import Pool
    n, gens, out = int(argv[0]), int(argv[1]), argv[2]
    es = cma.CMAEvolutionStrategy([0.0] * len(NAMES), 0.25, {'popsize': 10, 'seed': 1, 'verbose': -9})
    best = (-1, None)
    with Pool(2) as pool:
        for gen in range(gens):
            X = es.ask()
            # two halves of the episodes on the two workers
            jobs = [(x, n // 2, 1, 0) for x in X] + [(x, n // 2, 1, n // 2) for x in X]
            f = pool.map(_job, jobs)
            s = [(f[i] + f[i + len(X)]) / 2 for i in range(len(X))]
            es.tell(X, [-v for v in s])
            i = int(np.argmax(s))
            if s[i] > best[0]: best = (s[i], params_of(X[i]))
            print(f"gen {gen} max {max(s):.4f} mean {np.mean(s):.4f} best {best[0]:.4f} {json.dumps({k: round(v, 3) for k, v in best[1].items()})}", flush=True)
            json.dump({'best': best[0], 'params': best[1], 'gen': gen}, open(out, 'w'))


if __name__ == '__main__':
    if sys.argv[1] == 'eval':           # far_guide.py eval EPISODES SEED '{"margin": 0.8, "tau_f": 0.6}' ...
        for spec in sys.argv[4:]:
            s, b, f = evaluate(json.loads(spec), int(sys.argv[2]), int(sys.argv[3]))
            print(f"{spec:60s} {s:.4f} bins " + " ".join(f"{x:.3f}" for x in b) + f" out of propellant {f:.4f}", flush=True)
    else:
        _cmaes(sys.argv[1:])
