"""One resolver from a `--policy` string to a controller factory, for every controller this project makes.

    baseline, baseline-ff, guide,              the classical controllers of sim/ (sim.evaluate.BUILTIN_POLICIES)
    guide-gate2, guide-wind
    PATH                                        a policy file (train.policy), flown by train.controller
    golden:PATH                                 the torch golden reference of a policy file's C (export.golden)
    c:DIR                                       the C that `rajs-export c` wrote to DIR, built for this host (cffi)
    pil:DIR                                     its aarch64 build under qemu-aarch64, over a pipe (export.loop)

`resolve` is what rajs-eval, the Monte Carlo table, the margin sweeps and the bench/ diagnostics call;
`factory_for` is its cached form for the workers of a sharded run, so each process resolves (loads the
policy file, builds the C) once per run, not once per chunk.
"""

from __future__ import annotations

import functools
import json
import os

from sim.config import PlantConfig
from sim.evaluate import BUILTIN_POLICIES, PolicyFactory

PREFIXES = ("c:", "pil:", "golden:")


def _policy_file(name: str, config: PlantConfig, flag: str = "--policy") -> tuple[PolicyFactory, str]:
    from train import policy as pf
    from train.controller import policy_factory

    try:
        factory, policy = policy_factory(name)
    except pf.PolicyFileError as e:
        raise ValueError(f"{flag}: {e}") from None
    spec = policy.spec
    feats = f", features {list(spec.features)}" if getattr(spec, "features", ()) else ""
    return factory, (f"policy file {name} ({spec.name}, {spec.action_mode.mode} actions, "
                     f"hidden {list(spec.hidden)}{feats}), wind unobserved")


def resolve(name: str, config: PlantConfig, flag: str = "--policy") -> tuple[PolicyFactory, str]:
    """(factory, description) of the controller `name` names, or a ValueError naming it and the problem."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{flag}: empty policy name")
    if name in BUILTIN_POLICIES:
        return BUILTIN_POLICIES[name]
    if name.startswith(PREFIXES):
        from export import loop
        try:
            return loop.resolve(name, config)
        except loop.LoopError as e:
            raise ValueError(str(e).replace("--policy", flag, 1)) from None
    if os.path.isdir(name):
        raise ValueError(f"{flag}: {name} is a directory, not a policy file (a C folder is c:{name})")
    if not os.path.exists(name):
        raise ValueError(f"{flag}: unknown policy {name!r}: not one of {sorted(BUILTIN_POLICIES)}, "
                         f"c:DIR, pil:DIR, golden:FILE, nor an existing policy file")
    return _policy_file(name, config, flag)


@functools.lru_cache(maxsize=16)
def _cached(name: str, plant_json: str, flag: str) -> tuple[PolicyFactory, str]:
    return resolve(name, PlantConfig.from_dict(json.loads(plant_json)), flag)


def resolve_once(name: str, config: PlantConfig, flag: str = "--policy") -> tuple[PolicyFactory, str]:
    """resolve(), cached per process for a given name and plant: a run resolves each controller once."""
    return _cached(name, json.dumps(config.to_dict(), sort_keys=True), flag)


def factory_for(name: str, config: PlantConfig) -> PolicyFactory:
    """The factory of resolve_once() (what a sharded run's chunks call)."""
    return resolve_once(name, config)[0]


def policy_file_of(name: str) -> str | None:
    """The file a --policy string names (PATH, golden:PATH), or None (a built-in, c:DIR, pil:DIR)."""
    if name in BUILTIN_POLICIES or name.startswith(("c:", "pil:")):
        return None
    path = name.partition(":")[2] if name.startswith("golden:") else name
    return path if os.path.isfile(path) else None


def policy_sha256(name: str) -> str | None:
    """The sha256 of the policy file a controller flies: the file itself (PATH, golden:PATH), or the one a
    `rajs-export c` folder was exported from (c:DIR, pil:DIR, from its manifest); None for a built-in or a C
    folder exported from an ONNX graph. So the statistics of a policy and of its C name the same network."""
    import glob
    from train.checkpoint import sha256
    path = policy_file_of(name)
    if path is not None:
        return sha256(path)
    if name.startswith(("c:", "pil:")):
        manifests = glob.glob(os.path.join(name.partition(":")[2], "*_manifest.json"))
        if len(manifests) == 1:
            try:
                with open(manifests[0]) as f:
                    return json.load(f)["source"]["policy"]["sha256"]
            except (OSError, ValueError, KeyError, TypeError):
                return None
    return None

