import json
import subprocess
import sys

import numpy as np

from app.cli import main
from model.io.ga6d_io import write_points, write_prompts


def _json(capsys, *argv):
    assert main(["info", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_counts_on_the_real_samples(samples_root, capsys):
    out = _json(capsys, samples_root)
    assert {k: out[k] for k in ("scenes", "point_clouds", "masks", "grasp_files", "grasps", "prompt_files")} == {
        "scenes": 190,
        "point_clouds": 40,
        "masks": 50,
        "grasp_files": 50,
        "grasps": 8060,
        "prompt_files": 50,
    }
    assert out["problems"] == [] and out["complete_scenes"] == 0


def test_problems_are_listed_with_file_and_reason(tmp_path, capsys):
    write_points(tmp_path, "ok", np.zeros((8, 6)))
    write_prompts(tmp_path, "ok", ["Grasp the mug"])
    (tmp_path / "pc" / "broken.npy").write_bytes(b"\x93NUMPY")
    out = _json(capsys, tmp_path)
    assert out["scenes"] == 2 and out["point_clouds"] == 1
    assert [p["file"].endswith("broken.npy") for p in out["problems"]] == [True]
    assert main(["info", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert "problems" in table and "broken.npy" in table


def test_not_a_dataset_exits_2_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "app.cli", "info", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "not a Grasp-Anything-6D dataset" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "app.cli", "info", str(tmp_path / "nope")], capture_output=True, text=True)
    assert proc.returncode == 2 and "not a folder" in proc.stderr


def test_json_error_on_a_bad_path(tmp_path):
    """``--json`` callers parse stdout: a bad path gives a JSON object with the error, and exit 2."""
    proc = subprocess.run([sys.executable, "-m", "app.cli", "info", str(tmp_path / "nope"), "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    body = json.loads(proc.stdout)
    assert body["dataset"] == str(tmp_path / "nope") and "not a folder" in body["error"]
