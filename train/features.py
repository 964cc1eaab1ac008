"""Policy input features: fixed-size state the step function keeps, so the policy can cancel what it cannot see.

The wind is unobserved and pushes steadily: a memoryless policy lands with an offset proportional to it.
A feature is computed in float32 from the observation and its own few floats of state, once per control
period, inside the policy's step function; its values are appended to the network input after the
observation and the applied command. This module is the one specification: the trainer's environments,
rajs-eval's torch controller and the exporter's golden reference call `FeatureState`, and the generated C
(export/templates/policy.c.j2) implements the same float32 operations in the same order, checked bit for
bit against it. State is reset at the start of an episode and at a guide-to-policy handover.

- `position_integral` (2 values, 2 floats of state): the integrals of the horizontal position,
  I ← clip(I + dt·p, −I_max, I_max) for p = x, z (m·s): integral action against a steady offset.
- `disturbance_estimate` (2 values, 5 floats of state): a low-pass estimate of the horizontal specific force
  that the thrust does not explain, d ← d + α·((v − v_prev)/dt − n·b − d) with n the measured axial load
  and b the small-angle lateral components of the body axis, ((90° − pitch)·π/180, −yaw·π/180) (m/s²); held
  at 0 until a previous velocity exists. The wind's push (and any other unmodelled force) shows here.
- `near_field` (6 values, no state): the position and velocity at the scale of the last seconds of the
  flight, clip(o·(1/s), −1, 1) for x, y, z (s = 25, 100, 25 m) and vx, vy, vz (s = 5, 20, 5 m/s). An input
  normalizer fitted on whole flights (altitude std about 500 m) squeezes the last metres into a few
  hundredths of a unit; these channels resolve them while the observation keeps the whole flight in range.
- `guide_state` (7 values, 11 floats of state): the braking-aware guide's own state (sim/guide.py with its
  default gains and the policy's nominal plant), stepped on the observation and the applied command as if
  the guide flew: its vertical and lateral velocity-error integrals /20 (m), its slew-limited tilt commands
  /0.5 (rad), its mass estimate as the share of the propellant left, and its latched engine-switch flag.
  What the guide remembers and the observation does not show; a DAgger copy of the guide needs it
  (docs/experiments/28-guide-state-oracle.md). Float64, computed by the guide's own code: it has no C yet,
  and the exporter refuses a policy with it, naming the feature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

F32 = np.float32
DEG_TO_RAD = F32(np.pi / 180.0)
POSITION_INTEGRAL_MAX = F32(5000.0)      # m·s: a bound on the integral state (no windup beyond it)
DISTURBANCE_ALPHA = F32(0.1)             # per control period: a 1 s time constant at 0.1 s
NEAR_FIELD_SCALE = ((0, 25.0), (1, 100.0), (2, 25.0), (3, 5.0), (4, 20.0), (5, 5.0))
"""near_field: (observation column, scale in m or m/s); the value is clip(o·F32(1/scale), −1, 1)."""
NEAR_FIELD_GAIN = tuple((col, F32(1.0 / scale)) for col, scale in NEAR_FIELD_SCALE)


@dataclass(frozen=True)
class Feature:
    name: str
    outputs: tuple[str, ...]      # names of the values appended to the input
    state: tuple[str, ...]        # names of the floats of state
    doc: str
    scale: float                  # a typical magnitude of its values (an untrained policy's normalizer)
    exportable: bool = True       # the generated C implements it (export/templates/policy.c.j2)


FEATURES: dict[str, Feature] = {
    "position_integral": Feature("position_integral", ("int_x_ms", "int_z_ms"), ("int_x", "int_z"),
                                 "integrals of the horizontal position (m·s)", 2000.0),
    "disturbance_estimate": Feature("disturbance_estimate", ("dist_x_mps2", "dist_z_mps2"),
                                    ("prev_vx", "prev_vz", "have_prev", "dist_x", "dist_z"),
                                    "low-pass horizontal specific force the thrust does not explain (m/s²)", 1.0),
    "near_field": Feature("near_field", ("near_x", "near_y", "near_z", "near_vx", "near_vy", "near_vz"), (),
                          "position and velocity at the last seconds' scale, clip(o/s, -1, 1)", 0.5),
    "guide_state": Feature("guide_state", ("guide_int_vy", "guide_int_vx", "guide_int_vz", "guide_tilt_x",
                                           "guide_tilt_z", "guide_propellant_share", "guide_stage2"),
                           ("int_vy", "int_vx", "int_vz", "tilt_x", "tilt_z", "mass_kg",
                            "last_pitch", "last_yaw", "last_roll", "last_throttle", "stage2"),
                           "the braking guide's integrators, tilt commands, propellant share and engine switch",
                           0.5, exportable=False),
}
GUIDE_STATE_SCALE = (20.0, 20.0, 20.0, 0.5, 0.5)
"""guide_state: the divisors of its first five values (integrals in m, tilt commands in rad)."""


class FeatureError(ValueError):
    """An unknown feature name; the message names it."""


def not_exportable(features: tuple[str, ...]) -> tuple[str, ...]:
    """The features among these that the generated C does not implement."""
    return tuple(f for f in features if not FEATURES[f].exportable)


def check(features: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Validated feature names (each known, none twice), in the given order."""
    out = tuple(features)
    for f in out:
        if f not in FEATURES:
            raise FeatureError(f"unknown feature {f!r} (this reader knows {sorted(FEATURES)})")
    if len(set(out)) != len(out):
        raise FeatureError(f"a feature is named twice in {list(out)}")
    return out


def output_names(features: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(o for f in features for o in FEATURES[f].outputs)


def n_outputs(features: tuple[str, ...]) -> int:
    return len(output_names(features))


class FeatureState:
    """Batched state of a tuple of features over n environments (float32; guide_state's float64)."""

    def __init__(self, features: tuple[str, ...], n: int, dt_s: float, plant=None) -> None:
        """plant: the nominal PlantConfig a model-based feature (guide_state) uses; None: the default plant."""
        self.features = check(features)
        self.dt = F32(dt_s)
        self.inv_dt = F32(1.0) / self.dt
        self.state = {f: np.zeros((n, len(FEATURES[f].state)), dtype=np.float64 if f == "guide_state" else F32)
                      for f in self.features}
        self._reset_rows = {f: np.zeros(len(FEATURES[f].state), dtype=self.state[f].dtype) for f in self.features}
        self._guide = None
        if "guide_state" in self.features:
            from sim.config import PlantConfig
            from sim.guide import BrakingGuide
            self._guide = BrakingGuide(plant if plant is not None else PlantConfig(), 1)
            self._guide.dt = float(dt_s)
            self._reset_rows["guide_state"] = self._pack(self._guide)[0]
            self.reset()

    @staticmethod
    def _pack(g) -> np.ndarray:
        return np.concatenate([np.stack([g.int_vy, g.int_vx, g.int_vz, g.tilt_x, g.tilt_z, g.mass_kg], axis=1),
                               g.last_action, g.stage2[:, None].astype(np.float64)], axis=1)

    def _guide_step(self, s: np.ndarray, obs: np.ndarray, applied: np.ndarray | None) -> np.ndarray:
        """Step the guide's state s (N, 11) in place on float64 observations; its values (N, 7)."""
        if applied is None:
            raise ValueError("guide_state: the feature needs the applied command (FeatureState.step(..., applied=))")
        g = self._guide
        g.set_state({"int_vy": s[:, 0], "int_vx": s[:, 1], "int_vz": s[:, 2], "tilt_x": s[:, 3], "tilt_z": s[:, 4],
                     "mass_kg": s[:, 5], "last_action": np.asarray(applied, dtype=np.float64),
                     "stage2": s[:, 10] > 0.5})
        g.act(np.asarray(obs, dtype=np.float64))
        s[:] = self._pack(g)
        dry = g.config.vehicle.dry_mass_kg
        m0 = g.config.initial.mass_kg[0]
        head = s[:, 0:5] / np.asarray(GUIDE_STATE_SCALE)
        return np.concatenate([head, ((s[:, 5] - dry) / (m0 - dry))[:, None], s[:, 10:11]], axis=1)

    def reset(self, env_indices: np.ndarray | None = None) -> None:
        idx = slice(None) if env_indices is None else env_indices
        for f, s in self.state.items():
            s[idx] = self._reset_rows[f]

    def compact(self, keep: np.ndarray) -> None:
        self.state = {f: s[keep] for f, s in self.state.items()}

    def arrays(self) -> dict[str, np.ndarray]:
        """The state arrays by feature name (for checkpoints)."""
        return self.state

    def step(self, obs: np.ndarray, commit: bool = True, applied: np.ndarray | None = None) -> np.ndarray:
        """(N, n_outputs) values for (N, 13) observations (float32; float64 where guide_state is among them);
        commit=False leaves the state as it was; applied: the (N, 4) command in effect (guide_state needs it)."""
        o = np.asarray(obs).astype(F32)
        out = []
        for f in self.features:
            s = self.state[f] if commit else self.state[f].copy()
            if f == "guide_state":
                out.append(self._guide_step(s, obs, applied))
            elif f == "position_integral":
                for k, col in ((0, 0), (1, 2)):
                    v = s[:, k] + self.dt * o[:, col]
                    s[:, k] = np.minimum(np.maximum(v, -POSITION_INTEGRAL_MAX), POSITION_INTEGRAL_MAX)
                out.append(s[:, 0:2].copy())
            elif f == "near_field":
                v = np.stack([o[:, col] * gain for col, gain in NEAR_FIELD_GAIN], axis=1)
                out.append(np.minimum(np.maximum(v, F32(-1.0)), F32(1.0)))
            else:  # disturbance_estimate
                have = s[:, 2] > F32(0.5)
                n_ax = o[:, 12]
                b = ((F32(90.0) - o[:, 6]) * DEG_TO_RAD, -(o[:, 7] * DEG_TO_RAD))
                for k, (vcol, prev, dist) in enumerate(((3, 0, 3), (5, 1, 4))):
                    a_meas = (o[:, vcol] - s[:, prev]) * self.inv_dt
                    resid = a_meas - n_ax * b[k]
                    new = s[:, dist] + DISTURBANCE_ALPHA * (resid - s[:, dist])
                    s[:, dist] = np.where(have, new, F32(0.0))
                    s[:, prev] = o[:, vcol]
                s[:, 2] = F32(1.0)
                out.append(s[:, 3:5].copy())
        if not out:
            return np.zeros((o.shape[0], 0), dtype=F32)
        return np.concatenate(out, axis=1)


def policy_input(obs: np.ndarray, applied: np.ndarray, features: FeatureState, incremental: bool,
                 commit: bool = True) -> np.ndarray:
    """[observation, applied command (incremental), feature values]; commit=False leaves the feature state
    as it is (the value bootstraps look ahead without stepping it)."""
    x = np.concatenate([obs, applied], axis=1) if incremental else obs
    if features.features:
        x = np.concatenate([x, features.step(obs, commit, applied).astype(np.float64)], axis=1)
    return x
