"""rajs-eval prints and writes Table III statistics; bad input exits non-zero and writes nothing."""

import json

from evaluation.cli import main


def test_eval_writes_table_iii_json(tmp_path, capsys):
    out = tmp_path / "stats.json"
    assert main(["--policy", "baseline", "--episodes", "24", "--seed", "3", "--json", str(out), "--no-progress"]) == 0
    stats = json.loads(out.read_text())
    assert stats["episodes"] == 24
    assert set(stats) >= {"success_rate", "landing_rate", "termination", "constraints", "f2"}
    assert set(stats["constraints"]) == {"x", "z", "vx", "vy", "vz", "pitch", "yaw", "pitch_rate", "yaw_rate"}
    assert abs(sum(stats["termination"].values()) - 1.0) < 1e-9
    assert "success rate" in capsys.readouterr().out


def test_eval_no_wind_flag_and_determinism(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["--episodes", "8", "--seed", "1", "--no-wind", "--json", str(a), "--no-progress"]) == 0
    assert main(["--episodes", "8", "--seed", "1", "--no-wind", "--json", str(b), "--no-progress"]) == 0
    assert json.loads(a.read_text()) == json.loads(b.read_text())
    assert json.loads(a.read_text())["wind"] is False


def test_bad_input_exits_nonzero_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x.json"
    assert main(["--policy", "nonsense", "--episodes", "4", "--json", str(out)]) == 2
    assert "--policy" in capsys.readouterr().err
    assert main(["--episodes", "0", "--json", str(out)]) == 2
    assert main(["--wind-max", "-3", "--episodes", "2", "--json", str(out)]) == 2
    assert "wind.speed_max_mps" in capsys.readouterr().err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_json_has_the_usual_file_mode(tmp_path):
    import os
    import stat

    out = tmp_path / "m.json"
    assert main(["--episodes", "2", "--json", str(out), "--no-progress"]) == 0
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask
    assert main(["--episodes", "2", "--batch-size", "0", "--no-progress"]) == 2
