"""The example scripts a robotics user copies run on the demo data and print what they promise."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from app.api.server import BackgroundServer
from app.api.service import ServiceState
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA
from app.clouds.scene_sources import open_source
from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT
from model.sampling.detector import Detector
from model.io.ga6d_io import Dataset

REPO = Path(__file__).resolve().parents[2]
SCENE = "synth-0-000000"
PROMPT = "Grasp the red box"


def _run(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *argv], cwd=REPO, capture_output=True, text=True, timeout=300)


def test_detect_cloud_on_a_ply_prints_base_frame_grasps(tmp_path):
    import open3d as o3d

    points = Dataset(REPO / "scenes").load_points(SCENE)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[:, :3].astype(np.float64)))
    pcd.colors = o3d.utility.Vector3dVector(points[:, 3:6].astype(np.float64))
    ply = tmp_path / "my-table.ply"
    assert o3d.io.write_point_cloud(str(ply), pcd)
    done = _run("examples/detect_cloud.py", str(ply), PROMPT, "--top", "3", "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["delivered"] == 64 and len(out["grasps"]) == 3 and out["grasps"][0]["passed"]
    assert set(out["grounding"]) >= {"found", "confidence", "object_points", "alternatives"}, "the shipped matcher grounds"
    for g in out["grasps"]:
        pose = np.array(g["pose_base"])
        np.testing.assert_allclose(pose[:3, 3], g["position_base_m"], atol=1e-4)
        # back in the camera frame the grasp sits in front of the sensor, where the table is
        assert 0.3 < (np.linalg.inv(DEFAULT_T_BASE_CAMERA) @ pose)[2, 3] < 1.5



def test_detect_cloud_says_what_is_wrong_in_one_line(tmp_path):
    missing = _run("examples/detect_cloud.py", str(tmp_path / "nowhere.ply"), PROMPT)
    assert missing.returncode == 2 and "Traceback" not in missing.stderr
    assert missing.stderr.startswith("detect_cloud.py: error:") and "nowhere" in missing.stderr


def test_robot_client_gets_the_best_grasp_from_the_service():
    state = ServiceState(open_source(REPO / "scenes"), Detector.from_checkpoint(DEFAULT_CHECKPOINT), T_base_camera=DEFAULT_T_BASE_CAMERA)
    server = BackgroundServer(state, port=0).start()
    try:
        done = _run("examples/robot_client.py", "--url", f"http://127.0.0.1:{server.port}", "--scene", SCENE, "--prompt", PROMPT)
        assert done.returncode == 0, done.stderr
        best = json.loads(done.stdout)["best"]
        assert best["rank"] == 1 and best["reason"].startswith("ok")
        np.testing.assert_allclose(np.array(best["pose_base"]), DEFAULT_T_BASE_CAMERA @ np.array(best["pose"]), atol=1e-9)
        bad = _run("examples/robot_client.py", "--url", f"http://127.0.0.1:{server.port}", "--scene", "nope", "--prompt", PROMPT)
        assert bad.returncode != 0 and "404" in bad.stderr
    finally:
        server.stop()


def test_view_rgbd_frame_opens_a_rendered_frame_in_the_viewer(tmp_path, synth_root):
    from PIL import Image

    from annotate.lift.lift_convention import intrinsics

    # a rendered synthetic table (colour JPEG, float depth in metres) as a camera driver saves it:
    # a millimetre 16-bit depth PNG and the intrinsics in a JSON
    scene = "synth-7-000000"
    depth_m = np.load(synth_root / "depth" / f"{scene}.npy")
    Image.fromarray(np.round(depth_m * 1000).astype(np.uint16)).save(tmp_path / "depth.png")
    K = intrinsics(depth_m.shape[1], depth_m.shape[0])
    (tmp_path / "camera.json").write_text(json.dumps({"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]}))
    done = _run("examples/view_rgbd_frame.py", "--rgb", str(synth_root / "image" / f"{scene}.jpg"),
                "--depth", str(tmp_path / "depth.png"), "--intrinsics", str(tmp_path / "camera.json"),
                "--depth-scale", "1000", "--out", str(tmp_path / "frames"), "--check", "--port", "0")
    assert done.returncode == 0, done.stderr
    check = re.search(r"check: scene '(.+)' opened: (\d+) points from (\d+) depth pixels, z ([\d.]+)\.\.([\d.]+) m; "
                      r"model loaded; viewer answers HTTP 200", done.stdout)
    assert check, done.stdout
    assert check[1] == scene and int(check[2]) == 8192 and int(check[3]) == int((depth_m > 0).sum())
    assert 0.3 < float(check[4]) < float(check[5]) < 1.5  # metres in front of the camera: the scale was applied
    assert re.search(r"open http://127\.0\.0\.1:\d+ in a browser", done.stdout), done.stdout
    # the kept folder is an RGB-D source the viewer command reopens
    assert sorted(p.name for p in (tmp_path / "frames" / scene).iterdir()) == ["color.png", "depth.png", "intrinsics.json"]
    assert open_source(tmp_path / "frames").scene_ids() == [scene]


def test_robot_client_waits_for_a_service_then_says_none_came(free_port):
    port = free_port
    done = _run("examples/robot_client.py", "--url", f"http://127.0.0.1:{port}", "--wait", "1.5", "--scene", SCENE,
                "--prompt", PROMPT)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert f"no service at http://127.0.0.1:{port} after 1.5 s" in done.stderr
