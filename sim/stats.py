"""Streamed, mergeable Table III statistics: any split of the episodes gives the same numbers, bit for bit.

An evaluation of 10^6 (or 10^8) episodes cannot keep every episode's result, and when the episodes are
flown by several processes or machines the shards' statistics must merge into exactly what one process
would have computed. Everything here is therefore an integer count or an exact sum:

- rates (success, landing, each ending, each constraint's satisfaction within landings, success per bin of
  Table I's initial-state ranges) are integer counts, with 95 % Wilson score intervals;
- the mean F2 is an exact sum of float64 values (`ExactSum`: per binary exponent an integer sum of the
  53-bit significands), rounded once at the end, so it does not depend on the order of the additions;
- the 99th-percentile error of each constraint comes from a log-bucketed histogram (`LogHistogram`, a
  DDSketch-style sketch with fixed bucket boundaries): the reported value is the representative of the
  bucket that holds the exact nearest-rank p99, whose relative error is at most `LogHistogram.rel_error`
  (0.5 %); values below 1e-6 of the unit share one bucket reported as 0. The same counts draw the
  terminal-error histograms of `rajs-eval --plots`. (The reported value of a bucket (l, u] is
  2u/(1 + γ), the point with equal relative error to both ends.)
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from .terminal import CONSTRAINED_NAMES, Reason

Z95 = 1.959963984540054          # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion; (0, 1) when n = 0."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = 0.0 if successes == 0 else max(0.0, centre - half)        # exact at the ends, not 1 − 1e-16
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


class ExactSum:
    """The exact sum of finite float64 values, mergeable in any order (integer significand sums per exponent)."""

    def __init__(self) -> None:
        self.parts: dict[int, int] = {}

    def add(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=np.float64).ravel()
        if not np.isfinite(v).all():
            raise ValueError("ExactSum: non-finite value")
        m, e = np.frexp(v)                                  # v = m·2^e, 0.5 <= |m| < 1
        sig = (m * 2.0**53).astype(np.int64)                # exact: |sig| < 2^53
        hi, lo = sig >> 26, sig & ((1 << 26) - 1)            # int64 sums of 10^9 values cannot overflow
        for ex in np.unique(e):
            sel = e == ex
            total = (int(hi[sel].sum()) << 26) + int(lo[sel].sum())
            self.parts[int(ex)] = self.parts.get(int(ex), 0) + total

    def merge(self, other: "ExactSum") -> None:
        for ex, s in other.parts.items():
            self.parts[ex] = self.parts.get(ex, 0) + s

    def fraction(self) -> Fraction:
        return sum((Fraction(s) * Fraction(2) ** (ex - 53) for ex, s in self.parts.items()), Fraction(0))

    def mean(self, n: int) -> float:
        """The exact sum divided by n, rounded once to float64."""
        return float(self.fraction() / n) if n else float("nan")


class LogHistogram:
    """Counts of non-negative values in log-spaced buckets of fixed boundaries (relative width 1 %)."""

    rel_error = 0.005                                   # |reported − exact| / exact for values >= floor
    gamma = (1 + rel_error) / (1 - rel_error)
    floor = 1e-6                                        # values below it (in the constraint's unit) -> bucket 0

    def __init__(self) -> None:
        self.counts: dict[int, int] = {}

    @classmethod
    def bucket(cls, values: np.ndarray) -> np.ndarray:
        v = np.asarray(values, dtype=np.float64)
        out = np.zeros(v.shape, dtype=np.int64)
        big = v >= cls.floor
        out[big] = np.ceil(np.log(v[big] / cls.floor) / math.log(cls.gamma)).astype(np.int64) + 1
        out[~np.isfinite(v)] = np.iinfo(np.int64).max        # NaN/Inf: above every finite bucket
        return out

    @classmethod
    def value(cls, b: int) -> float:
        """The representative of bucket b (0 for the floor bucket): relative error <= rel_error in it."""
        if b == 0:
            return 0.0
        if b == np.iinfo(np.int64).max:
            return float("inf")
        upper = cls.floor * cls.gamma ** (b - 1)
        return 2 * upper / (1 + cls.gamma)

    def add(self, values: np.ndarray) -> None:
        keys, counts = np.unique(self.bucket(values), return_counts=True)
        for k, c in zip(keys.tolist(), counts.tolist()):
            self.counts[k] = self.counts.get(k, 0) + c

    def merge(self, other: "LogHistogram") -> None:
        for k, c in other.counts.items():
            self.counts[k] = self.counts.get(k, 0) + c

    @property
    def n(self) -> int:
        return sum(self.counts.values())

    def quantile(self, q: float) -> float | None:
        """The nearest-rank q-quantile (rank ceil(q·n)) up to the bucket's relative error; None if empty."""
        n = self.n
        if n == 0:
            return None
        rank = max(1, math.ceil(q * n))
        seen = 0
        for k in sorted(self.counts):
            seen += self.counts[k]
            if seen >= rank:
                return self.value(k)
        raise AssertionError("unreachable")

    def edges_and_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Bucket representatives and counts in increasing order (for plotting)."""
        keys = sorted(self.counts)
        return np.array([self.value(k) for k in keys]), np.array([self.counts[k] for k in keys])


# Bins of Table I's initial-state ranges for the "where does it fail" statistics and figure.
RADIUS_EDGES_M = (0.0, 200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0, math.inf)
DIRECTION_BINS = 8                                      # horizontal velocity vs the bearing to the pad
# The unobserved mean wind's speed: where a controller without wind information loses its precision.
WIND_EDGES_MPS = (0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, math.inf)


def start_bins(initial_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: the bin of |r0| (horizontal distance from the pad) and of the angle between the initial
    horizontal velocity and the direction to the pad (bin 0: flying straight at it, 4: straight away)."""
    x, z, vx, vz = initial_obs[:, 0], initial_obs[:, 2], initial_obs[:, 3], initial_obs[:, 5]
    r = np.hypot(x, z)
    rbin = np.searchsorted(np.array(RADIUS_EDGES_M[1:-1]), r, side="right")
    to_pad = np.arctan2(-z, -x)
    ang = np.mod(np.arctan2(vz, vx) - to_pad + math.pi / DIRECTION_BINS, 2 * math.pi)
    dbin = np.minimum((ang / (2 * math.pi / DIRECTION_BINS)).astype(np.int64), DIRECTION_BINS - 1)
    return rbin, dbin


def wind_bins(wind_mps: np.ndarray, edges: tuple[float, ...] = WIND_EDGES_MPS) -> np.ndarray:
    """Per episode: the bin of the true mean wind's speed (`edges`, half-open, the last one open) from its
    (x, z) components."""
    return np.searchsorted(np.array(edges[1:-1]), np.hypot(wind_mps[:, 0], wind_mps[:, 1]), side="right")


def bin_label(row: dict, key: str) -> str:
    """"lo-hi" of one row of a `by_start` list (key "r0_m" or "wind_mps"; "lo-" for the open last bin)."""
    lo, hi = row[key]
    return f"{lo:g}-{'' if hi is None else format(hi, 'g')}"


def _binned(edges: tuple[float, ...], key: str, counts: list[list[int]]) -> list[dict]:
    return [{key: [edges[i], edges[i + 1] if math.isfinite(edges[i + 1]) else None],
             "episodes": int(e), "success_rate": int(s) / int(e) if e else None,
             "success_rate_ci95": list(wilson_interval(int(s), int(e))) if e else None}
            for i, (e, s) in enumerate(counts)]


class EvalStats:
    """Mergeable Table III statistics of a set of episodes (see the module docstring)."""

    def __init__(self) -> None:
        self.n = 0
        self.successes = 0
        self.landings = 0
        self.reasons = {r.name.lower(): 0 for r in Reason if r != Reason.RUNNING}
        self.satisfied = {name: 0 for name in CONSTRAINED_NAMES}
        self.errors = {name: LogHistogram() for name in CONSTRAINED_NAMES}        # physical, within landings
        self.f2 = ExactSum()
        nr, nd = len(RADIUS_EDGES_M) - 1, DIRECTION_BINS
        self.by_radius = np.zeros((nr, 2), dtype=np.int64)          # (episodes, successes) per |r0| bin
        self.by_direction = np.zeros((nd, 2), dtype=np.int64)
        self.by_wind = np.zeros((len(WIND_EDGES_MPS) - 1, 2), dtype=np.int64)
        self.loop: dict | None = None        # round trips of a controller in another process (PIL)
        self.return_codes: dict[int, int] | None = None      # C step return codes (c:, pil:, golden:)

    @classmethod
    def from_results(cls, results: dict[str, np.ndarray]) -> "EvalStats":
        s = cls()
        s.add(results)
        return s

    def add(self, results: dict[str, np.ndarray]) -> None:
        """Accumulate the per-episode results of `RocketCore.episode_results` (plus `initial_obs`)."""
        reason, landed, ok = results["reason"], results["landed"], results["success"]
        self.n += int(reason.size)
        self.successes += int(ok.sum())
        self.landings += int(landed.sum())
        for r in Reason:
            if r != Reason.RUNNING:
                self.reasons[r.name.lower()] += int((reason == r).sum())
        for k, name in enumerate(CONSTRAINED_NAMES):
            e = results["normalized_error"][landed, k]
            self.satisfied[name] += int((e <= 1.0).sum())
            self.errors[name].add(results["physical_error"][landed, k])
        self.f2.add(results["f2"])
        if "initial_obs" in results:
            rbin, dbin = start_bins(results["initial_obs"])
            np.add.at(self.by_radius, (rbin, 0), 1)
            np.add.at(self.by_radius, (rbin, 1), ok.astype(np.int64))
            np.add.at(self.by_direction, (dbin, 0), 1)
            np.add.at(self.by_direction, (dbin, 1), ok.astype(np.int64))
        if "wind_mps" in results:
            wbin = wind_bins(results["wind_mps"])
            np.add.at(self.by_wind, (wbin, 0), 1)
            np.add.at(self.by_wind, (wbin, 1), ok.astype(np.int64))

    def add_loop_timing(self, t: dict) -> None:
        """Merge a controller's round-trip timing (exchanges, total_s, max_s, rows_per_exchange)."""
        if self.loop is None:
            self.loop = {"exchanges": 0, "total_s": ExactSum(), "max_s": 0.0, "rows_per_exchange": 0,
                         "over_deadline": 0, "deadline_s": t.get("deadline_s")}
        self.loop["exchanges"] += t["exchanges"]
        self.loop["total_s"].add(np.array([t["total_s"]]))
        self.loop["max_s"] = max(self.loop["max_s"], t["max_s"])
        self.loop["rows_per_exchange"] = max(self.loop["rows_per_exchange"], t["rows_per_exchange"])
        self.loop["over_deadline"] += t.get("over_deadline", 0)

    def add_return_codes(self, counts: dict[int, int]) -> None:
        """Merge a C controller's count of return codes per control step of a running episode."""
        if self.return_codes is None:
            self.return_codes = {}
        for code, k in counts.items():
            self.return_codes[int(code)] = self.return_codes.get(int(code), 0) + int(k)

    def merge(self, other: "EvalStats") -> "EvalStats":
        self.n += other.n
        self.successes += other.successes
        self.landings += other.landings
        for k in self.reasons:
            self.reasons[k] += other.reasons[k]
        for name in CONSTRAINED_NAMES:
            self.satisfied[name] += other.satisfied[name]
            self.errors[name].merge(other.errors[name])
        self.f2.merge(other.f2)
        self.by_radius += other.by_radius
        self.by_direction += other.by_direction
        self.by_wind += other.by_wind
        if other.return_codes is not None:
            self.add_return_codes(other.return_codes)
        if other.loop is not None:
            o = other.loop
            self.add_loop_timing({"exchanges": 0, "total_s": 0.0, "max_s": o["max_s"],
                                  "rows_per_exchange": o["rows_per_exchange"], "over_deadline": o["over_deadline"],
                                  "deadline_s": o["deadline_s"]})
            self.loop["exchanges"] += o["exchanges"]
            self.loop["total_s"].merge(o["total_s"])
        return self

    def to_dict(self) -> dict:
        """Table III as a JSON-ready dict: rates over all episodes (with 95 % Wilson intervals), constraints
        within landings (satisfaction with its interval, p99 of the physical error from the sketch)."""
        n = self.n

        def rate(k: int, of: int) -> float | None:
            return k / of if of else None

        constraints = {}
        for name in CONSTRAINED_NAMES:
            sat = self.satisfied[name]
            constraints[name] = {
                "satisfaction_rate": rate(sat, self.landings),
                "satisfaction_rate_ci95": list(wilson_interval(sat, self.landings)) if self.landings else None,
                "p99_error": self.errors[name].quantile(0.99),
            }
        by_radius = _binned(RADIUS_EDGES_M, "r0_m", self.by_radius.tolist())
        width = 360.0 / DIRECTION_BINS
        by_direction = [{"angle_deg": [i * width - width / 2, i * width + width / 2],
                         "episodes": int(e), "success_rate": rate(int(s), int(e)),
                         "success_rate_ci95": list(wilson_interval(int(s), int(e))) if e else None}
                        for i, (e, s) in enumerate(self.by_direction.tolist())]
        out = {
            "episodes": int(n),
            "success_rate": rate(self.successes, n),
            "success_rate_ci95": list(wilson_interval(self.successes, n)),
            "landing_rate": rate(self.landings, n),
            "landing_rate_ci95": list(wilson_interval(self.landings, n)),
            "termination": {k: (v / n if n else None) for k, v in self.reasons.items()},
            "termination_ci95": {k: list(wilson_interval(v, n)) for k, v in self.reasons.items()},
            "constraints": constraints,
            "f2": self.f2.mean(n) if n else None,
            "p99_method": f"log-bucketed histogram, relative error <= {LogHistogram.rel_error:g} "
                          f"(values below {LogHistogram.floor:g} reported as 0)",
            "by_start": {"radius": by_radius, "direction": by_direction,
                         "direction_note": "angle between the initial horizontal velocity and the bearing to "
                                           "the pad (0: towards it, 180: away)",
                         "wind": _binned(WIND_EDGES_MPS, "wind_mps", self.by_wind.tolist()),
                         "wind_note": "speed of the true mean wind (unobserved by the controller) in m/s"},
        }
        if self.return_codes is not None:
            calls = sum(self.return_codes.values())
            out["c_return_codes"] = {
                "steps": calls, "nonzero": calls - self.return_codes.get(0, 0),
                "by_code": {str(k): v for k, v in sorted(self.return_codes.items())},
                "note": "NAME_step's return code per control step of every running episode (0: OK; the "
                        "others are named in NAME.h); a non-zero code holds the previous command"}
        if self.loop is not None and self.loop["exchanges"]:
            lp = self.loop
            out["loop_round_trip"] = {
                "exchanges": lp["exchanges"], "rows_per_exchange": lp["rows_per_exchange"],
                "mean_ms": 1e3 * lp["total_s"].mean(lp["exchanges"]), "max_ms": 1e3 * lp["max_s"],
                "over_deadline": lp["over_deadline"], "deadline_ms": None if lp["deadline_s"] is None else 1e3 * lp["deadline_s"],
                "note": "wall-clock time from sending a request to the last byte of its reply (varies run to run); "
                        "over_deadline: exchanges answered after one control period"}
        return out


def margin(x, success, nominal: float, loss: float = 0.01) -> tuple[float | None, float | None]:
    """The margins of a success curve sampled at x: the largest changes below and above the nominal point
    (x − nominal: negative, positive) up to which no sample has lost more than `loss` of the nominal
    success (one point: 0.01). None where the curve has no sample on that side. ValueError if the
    nominal is not one of the x."""
    x, s = np.asarray(x, dtype=float), np.asarray(success, dtype=float)
    order = np.argsort(x)
    x, s = x[order], s[order]
    hits = np.flatnonzero(np.isclose(x, nominal, rtol=0.0, atol=1e-9))
    if hits.size != 1:
        raise ValueError(f"nominal {nominal} is not one of the sampled points {x.tolist()}")
    i0 = int(hits[0])
    floor = s[i0] - loss - 1e-12
    out: list[float | None] = []
    for step in (-1, 1):
        best, i = None, i0 + step
        while 0 <= i < x.size and s[i] >= floor:
            best = round(float(x[i] - x[i0]), 9)        # 1.3 − 1.0 is 0.3, not 0.30000000000000004
            i += step
        out.append(best)
    return out[0], out[1]
