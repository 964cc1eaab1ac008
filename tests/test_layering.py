"""Imports flow one way: sim ← train ← export ← evaluation. No package imports one above it, and nothing
imports evaluation (read from the source with ast, so a lazy import inside a function counts too)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ORDER = ("sim", "train", "export", "evaluation")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_no_package_imports_one_above_it():
    bad = []
    for level, pkg in enumerate(ORDER):
        above = set(ORDER[level + 1:])
        for f in sorted((ROOT / pkg).rglob("*.py")):
            hit = _imports(f) & above
            if hit:
                bad.append(f"{f.relative_to(ROOT)} imports {sorted(hit)}")
    assert not bad, "; ".join(bad)


def test_the_checker_sees_a_lazy_upward_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from export.loop import resolve\n    import evaluation.cli\n")
    assert _imports(f) == {"export", "evaluation"}


def test_a_run_resolves_its_policy_file_once_however_many_chunks(monkeypatch, tmp_path, capsys):
    import shutil
    import train.controller as tc
    from evaluation import resolve as R
    from evaluation.cli import main as eval_main
    calls = []
    real = tc.policy_factory

    def counting(path, *a, **kw):
        calls.append(path)
        return real(path, *a, **kw)

    monkeypatch.setattr(tc, "policy_factory", counting)
    R._cached.cache_clear()
    pol = tmp_path / "p.pt"
    shutil.copy(ROOT / "policies" / "untrained.pt", pol)       # a path no other test has cached
    assert eval_main(["--policy", str(pol), "--episodes", "6", "--batch-size", "2", "--no-progress"]) == 0
    assert calls == [str(pol)]                                  # 3 chunks, one resolution
