import json
import shutil
from pathlib import Path

from annotate.labels.cloud_stats import STATS
from app.cli import main

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _json(capsys, *argv):
    assert main(["cloud-stats", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_table_on_the_demo_scenes(capsys):
    assert main(["cloud-stats", str(SCENES), "--limit", "3", "--names", "ours"]) == 0
    out = capsys.readouterr().out
    assert "ours: 3 clouds" in out
    table = [line for line in out.splitlines() if line.startswith("|")]
    assert table[0] == "| stat | ours |" and len(table) == 2 + len(STATS)
    out = _json(capsys, SCENES, "--limit", "2")
    assert [r["scene"] for r in out["rows"]["scenes"]] == ["synth-0-000000", "synth-0-000001"]
    lo, med, hi = out["columns"]["scenes"]["background_share"]
    assert 0.8 < lo <= med <= hi <= 1.0  # a tabletop filling the frame: mostly plane


def test_real_samples_and_ours_are_told_apart(samples_root, capsys):
    """The statistics docs/cloud-stats.md leans on separate the real samples from ours."""
    out = _json(capsys, samples_root, SCENES, "--names", "real,ours", "--limit", "20")
    real, ours = out["columns"]["real"], out["columns"]["ours"]
    assert len(out["rows"]["real"]) == 20 and out["skipped"]["real"] == []
    assert real["edge_sharpness"][2] < ours["edge_sharpness"][0]  # real edges bleed, ours are steps
    assert real["colour_texture"][0] > ours["colour_texture"][2]  # image texture against flat paint
    assert real["background_share"][1] < ours["background_share"][0]  # objects fill more of a real frame
    assert real["behind_share"][1] > ours["behind_share"][2]  # and a real background is no plane


def test_bad_clouds_are_skipped_with_a_warning(tmp_path, capsys):
    (tmp_path / "pc").mkdir()
    for name in ("synth-0-000000.npy", "synth-0-000001.npy"):
        shutil.copy(SCENES / "pc" / name, tmp_path / "pc" / name)
    data = (SCENES / "pc" / "synth-0-000002.npy").read_bytes()
    (tmp_path / "pc" / "cut.npy").write_bytes(data[: len(data) // 2])
    (tmp_path / "pc" / "zero.npy").write_bytes(b"")
    assert main(["cloud-stats", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "2 clouds" in captured.out and "2 skipped" in captured.out
    warnings = [line for line in captured.err.splitlines() if "warning: skipped" in line]
    assert len(warnings) == 2 and any("cut" in w for w in warnings) and any("zero" in w for w in warnings)


def test_user_errors_exit_2(tmp_path, capsys):
    assert main(["cloud-stats", str(SCENES), str(SCENES), "--names", "a"]) == 2
    assert "one non-empty name per DIR" in capsys.readouterr().err
    assert main(["cloud-stats", str(SCENES), str(SCENES)]) == 2
    assert "must differ" in capsys.readouterr().err
    assert main(["cloud-stats", str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert main(["cloud-stats", str(SCENES), "--limit", "0"]) == 2
    (tmp_path / "pc").mkdir()
    assert main(["cloud-stats", str(tmp_path)]) == 2
    assert "no readable point cloud" in capsys.readouterr().err
