import json

import numpy as np

from app.cli import main
from app.ik.base_pose import save_base_pose


def _down(x, y, z):
    P = np.eye(4)
    P[:3, :3] = np.diag([1.0, -1.0, -1.0])
    P[:3, 3] = [x, y, z]
    return P


def test_reach_json_per_grasp(tmp_path, capsys):
    np.savez(tmp_path / "g.npz", poses=np.stack([_down(0.6, 0, 0.3), _down(1.6, 0, 0.3)]), widths=np.full(2, 0.05))
    base = save_base_pose(tmp_path / "base.json", np.eye(4))
    assert main(["reach", "--grasps", str(tmp_path / "g.npz"), "--base-pose", str(base), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["grasps"]
    assert [g["reachable"] for g in out] == [True, False]
    assert len(out[0]["q"]) == 7 and out[0]["position_error_m"] < 0.002 and "orientation_error_deg" in out[0]


def test_reach_refuses_a_file_without_poses(tmp_path, capsys):
    np.savez(tmp_path / "x.npz", widths=np.ones(3))
    assert main(["reach", "--grasps", str(tmp_path / "x.npz")]) == 2
    assert "no 'poses'" in capsys.readouterr().err
