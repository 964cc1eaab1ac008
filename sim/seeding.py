"""Counter-based random numbers: every draw is a pure function of (seed, episode id, stream, counter).

Episode i's initial state and wind therefore depend only on (seed, i), never on the batch size or on
how episodes are chunked. SplitMix64 (Steele et al. 2014) is a well-mixed 64-bit finaliser, cheap to
vectorise with numpy's wrapping uint64 arithmetic.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _splitmix64(x: np.ndarray) -> np.ndarray:
    x = x + _GOLDEN
    x = (x ^ (x >> np.uint64(30))) * _M1
    x = (x ^ (x >> np.uint64(27))) * _M2
    return x ^ (x >> np.uint64(31))


def uniform01(seed: int | np.ndarray, episode_ids: np.ndarray, stream: int,
              counter: int | np.ndarray = 0) -> np.ndarray:
    """U[0, 1) doubles, one per episode id, for the given stream and counter (seed may be per id)."""
    seeds = np.asarray(seed, dtype=np.int64)
    if seeds.size and seeds.min() < 0:
        raise ValueError(f"seed: must be >= 0, got {seed}")
    ids = np.asarray(episode_ids, dtype=np.int64)
    if ids.size and ids.min() < 0:
        raise ValueError("episode_ids: must be >= 0")
    with np.errstate(over="ignore"):
        key = _splitmix64(seeds.astype(np.uint64))
        x = _splitmix64(key ^ ids.astype(np.uint64))
        x = _splitmix64(x ^ np.uint64(stream) * _M2)
        x = _splitmix64(x + np.asarray(counter, dtype=np.uint64))
    return (x >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def normal(seed: int | np.ndarray, episode_ids: np.ndarray, stream: int, counter: int | np.ndarray = 0) -> np.ndarray:
    """Standard normal draws (Box-Muller on two independent uniform streams)."""
    u1 = uniform01(seed, episode_ids, 2 * stream + 1_000_001, counter)
    u2 = uniform01(seed, episode_ids, 2 * stream + 1_000_002, counter)
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)


def centred(seed: int, episode_ids: np.ndarray, stream: int, centre: float, half_width: float) -> np.ndarray:
    """U(centre − half_width, centre + half_width)."""
    return centre + half_width * (2.0 * uniform01(seed, episode_ids, stream) - 1.0)
