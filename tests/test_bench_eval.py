"""bench/bench_eval.py on a few episodes: alternating policy/peer pairs, medians of what was measured,
the JSON written whole, a bad output path refused before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from tests.bench_helpers import bench_module


def test_pairs_alternate_and_the_medians_are_of_the_runs(tmp_path, capsys):
    bench = bench_module("bench_eval")
    out = tmp_path / "ratio.json"
    threads = torch.get_num_threads()
    try:
        rc = bench.main(["--policy", "policies/ppo-rajs-s.pt", "--episodes", "24", "--batch-size", "12",
                         "--workers", "1", "--no-split", "--repeat", "3", "--json", str(out)])
    finally:
        torch.set_num_threads(threads)
    assert rc == 0
    r = json.loads(out.read_text())
    w, peer = r["workers"]["1"], r["peer"]["workers"]["1"]
    assert r["repeat"] == 3 and len(w["episodes_per_s_runs"]) == 3 == len(peer["ratio_runs"])
    assert w["episodes_per_s"] == pytest.approx(np.median(w["episodes_per_s_runs"]))
    ratios = [a / b for a, b in zip(w["episodes_per_s_runs"], peer["episodes_per_s_runs"])]
    assert peer["ratio_runs"] == pytest.approx(ratios) and peer["ratio"] == pytest.approx(np.median(ratios))
    assert 0.0 <= w["success_rate"] <= 1.0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("--workers 1:")]
    kinds = ["peer" if ": baseline " in ln else "policy" for ln in lines if "median" not in ln]
    assert kinds == ["policy", "peer"] * 3


def test_bad_output_path_is_refused_before_the_work(tmp_path, capsys):
    bench = bench_module("bench_eval")
    with pytest.raises(SystemExit) as e:
        bench.main(["--episodes", "4", "--no-split", "--json", str(tmp_path)])
    assert e.value.code == 2
    assert "is a directory" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        bench.main(["--episodes", "4", "--no-split", "--repeat", "0"])
    assert e.value.code == 2 and "--repeat" in capsys.readouterr().err
