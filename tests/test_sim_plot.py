"""The trajectory figure command writes a PNG atomically and refuses a bad output path."""

from evaluation.trajectories import main


def test_plot_writes_png(tmp_path):
    out = tmp_path / "t.png"
    assert main(["--episodes", "3", "--seed", "1", "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.png"]


def test_plot_refuses_missing_directory(tmp_path, capsys):
    assert main(["--episodes", "3", "-o", str(tmp_path / "nope" / "t.png")]) == 2
    assert "-o" in capsys.readouterr().err
