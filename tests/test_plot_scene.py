from uavjax.cli import plot_scene


def test_writes_png(tmp_path):
    out = tmp_path / "pics" / "rural.png"
    assert (
        plot_scene.main(["--scene", "rural", "--targets", "10", "--out", str(out)]) == 0
    )
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 20_000
    assert not list(out.parent.glob("*.tmp.png"))


def test_cli_bad_scene_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # in this process: argparse's errors exit
    try:
        code = plot_scene.main(["--scene", "moon"])
    except SystemExit as e:
        code = e.code
    assert code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error")]
    assert lines == [lines[0]] and "unknown preset 'moon'" in lines[0]
    assert not list(tmp_path.iterdir())  # nothing written
