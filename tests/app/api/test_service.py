"""Every endpoint of the REST service through FastAPI's TestClient, bad input included."""

import io
import json
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from annotate.lift_job import lift_dataset
from annotate.review.review_store import ReviewStore
from app.api.server import read_token
from app.api.service import ServiceState, create_app
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA
from app.ik.robot import load_robot
from app.clouds.scene_sources import open_source
from model.sampling.detector import Detector
from model.errors import InputError

REPO = Path(__file__).resolve().parents[3]
SCENE = "synth-0-000000"


@pytest.fixture(scope="module")
def detector(ckpt):
    return Detector.from_checkpoint(ckpt, device="cpu")


@pytest.fixture(scope="module")
def client(detector):
    state = ServiceState(open_source(REPO / "scenes"), detector, robot=load_robot(), T_base_camera=DEFAULT_T_BASE_CAMERA)
    return TestClient(create_app(state))


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _png(arr) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def test_health_scenes_and_points(client):
    h = client.get("/healthz").json()
    assert h["model_loaded"] and h["text_encoder"] == "minilm" and h["device"] == "cpu"
    page = client.get("/scenes", params={"offset": 10, "limit": 5}).json()
    assert page["total"] == 12 and [s["id"] for s in page["scenes"]] == ["synth-0-000010", "synth-0-000011"]
    meta = client.get(f"/scenes/{SCENE}").json()
    assert meta["points"] == 8192 and len(meta["prompts"]) == 6
    pts = np.load(io.BytesIO(client.get(f"/scenes/{SCENE}/points").content))
    assert pts.shape == (8192, 6)
    assert len(client.get(f"/scenes/{SCENE}/points", params={"format": "json"}).json()["points"]) == 8192
    assert client.get("/scenes/nope").status_code == 404
    assert client.get("/openapi.json").json()["info"]["title"] == "LGrasp6D Studio API"


def body_k(client) -> int:
    from model.defaults import DEFAULT_OVERSAMPLE

    return DEFAULT_OVERSAMPLE


def test_detect_a_scene_ranked_with_flags_and_base_poses(client):
    prompt = client.get(f"/scenes/{SCENE}").json()["prompts"][0]
    r = client.post("/detect", json={"scene_id": SCENE, "prompt": prompt, "n": 12, "steps": 5, "seed": 3})
    assert r.status_code == 200, r.text
    body = r.json()
    assert [g["rank"] for g in body["grasps"]] == list(range(1, 13))
    g = body["grasps"][0]
    assert np.array(g["pose"]).shape == (4, 4) and g["target"] is not None
    assert np.allclose(np.array(g["pose_base"]), DEFAULT_T_BASE_CAMERA @ np.array(g["pose"]))
    assert set(body["timings"]) == {"queue_ms", "encode_ms", "ground_ms", "sample_ms", "check_ms", "repair_ms", "score_ms", "total_ms"}
    assert body["candidates"] == 12 * body_k(client) and not body["raw"]
    flags = [g["passed"] for g in body["grasps"]]
    assert flags == sorted(flags, reverse=True), "grasps that pass the checks come first"
    assert all(g["passed"] == (not g["collision"] and g["held_points"] > 0) for g in body["grasps"])
    assert all(g["reason"].startswith("ok") == g["passed"] for g in body["grasps"])
    raw = client.post("/detect", json={"scene_id": SCENE, "prompt": prompt, "n": 12, "steps": 5, "seed": 3, "raw": True}).json()
    assert raw["raw"] and raw["candidates"] == 12 and all(g["repair"] is None for g in raw["grasps"])
    again = client.post("/detect", json={"scene_id": SCENE, "prompt": prompt, "n": 12, "steps": 5, "seed": 3}).json()
    assert again["grasps"] == body["grasps"], "same request and seed, same grasps"
    explicit = {"scene_id": SCENE, "prompt": prompt, "n": 12, "steps": 5, "seed": 3}
    default = client.app.state.service.detector.default_npg  # no npg field: the checkpoint's choice
    assert client.post("/detect", json={**explicit, "npg": default}).json()["grasps"] == body["grasps"]
    assert client.post("/detect", json={**explicit, "npg": not default}).json()["grasps"] != body["grasps"]


def test_detect_takes_a_guidance_form_and_says_which_it_used(client):
    prompt = client.get(f"/scenes/{SCENE}").json()["prompts"][0]
    base = {"scene_id": SCENE, "prompt": prompt, "n": 8, "steps": 5, "seed": 1, "npg": True}
    paper = client.post("/detect", json=base).json()
    assert paper["guidance"] == "paper w=0.2"
    cfg = client.post("/detect", json={**base, "guidance": "cfg"}).json()
    assert cfg["guidance"] == "cfg w=1.5", "a named form gets its own default scale"
    assert cfg["grasps"] != paper["grasps"]
    composable = client.post("/detect", json={**base, "guidance": "composable", "w": 1.0, "w_neg": 0.0, "raw": True}).json()
    plain = client.post("/detect", json={**base, "npg": False, "raw": True}).json()
    assert composable["guidance"] == "composable w=1 w_neg=0" and plain["guidance"] is None
    for a, b in zip(composable["grasps"], plain["grasps"]):  # its neutral setting is the conditional model
        np.testing.assert_allclose(a["pose"], b["pose"], atol=1e-4)
    bad = client.post("/detect", json={**base, "guidance": "cfg", "w_neg": 1.0})
    assert bad.status_code == 422 and "w_neg" in bad.text
    assert client.post("/detect", json={**base, "guidance": "loud"}).status_code == 422


def test_detect_from_uploaded_points_and_depth(client):
    rng = np.random.default_rng(0)
    cloud = np.c_[rng.uniform(-0.2, 0.2, (9000, 2)), rng.uniform(0.5, 0.8, 9000), rng.uniform(0, 1, (9000, 3))]
    params = json.dumps({"prompt": "grasp the cup", "n": 4, "steps": 3})
    r = client.post("/detect", files={"points": ("p.npy", _npy(cloud))}, data={"params": params})
    assert r.status_code == 200, r.text
    assert r.json()["points"] == 8192 and r.json()["grasps"][0]["target"] is None
    depth = np.full((120, 160), 700, np.uint16)
    mask = np.zeros((120, 160), np.uint8)
    mask[40:80, 60:100] = 255
    intr = json.dumps({"fx": 150.0, "fy": 150.0, "cx": 80.0, "cy": 60.0})
    files = {"depth": ("d.png", _png(depth)), "rgb": ("c.png", _png(np.full((120, 160, 3), 90, np.uint8))), "mask": ("m.png", _png(mask))}
    r = client.post("/detect", files=files, data={"params": params, "intrinsics": intr})
    assert r.status_code == 200, r.text
    assert all(g["target"] is not None for g in r.json()["grasps"])


@pytest.mark.parametrize(
    "files, data, message",
    [
        ({"points": ("p.npy", _npy(np.ones((100, 3), np.complex64)))}, {}, "numbers"),
        ({"points": ("p.npy", _npy(np.full((600, 3), np.nan)))}, {}, "NaN"),
        ({"points": ("p.npy", _npy(np.zeros((0, 3))))}, {}, "empty"),
        ({"points": ("p.npy", b"\x93NUMPY\x01\x00garbage")}, {}, "points"),
        ({"points": ("p.npy", _npy(np.ones((100, 4))))}, {}, r"\(N, 3\)"),
        ({"depth": ("d.png", b"")}, {"intrinsics": "{}"}, "depth: empty"),
        ({"depth": ("d.npy", _npy(np.zeros((0, 5), np.float32)))}, {"intrinsics": '{"fx": 1, "fy": 1, "cx": 0, "cy": 0}'}, "H, W"),
        ({"depth": ("d.png", _png(np.full((40, 40), 700, np.uint16)))}, {"intrinsics": '{"fx": -5, "fy": 1, "cx": 1, "cy": 1}'}, "fx and fy must be 1..1e"),
        ({"depth": ("d.png", _png(np.full((40, 40), 700, np.uint16)))}, {"intrinsics": '{"fx": 50, "fy": 50, "cx": 900, "cy": 1}'}, "outside"),
        ({"depth": ("d.png", _png(np.full((40, 40), 700, np.uint16)))}, {}, "intrinsics"),
        ({"other": ("x.bin", b"123")}, {}, "needs a 'points'"),
    ],
)
def test_malformed_uploads_are_clear_422s(client, files, data, message):
    data = {"params": json.dumps({"prompt": "grasp the cup", "n": 2, "steps": 2}), **data}
    r = client.post("/detect", files=files, data=data)
    assert r.status_code == 422, r.text
    assert __import__("re").search(message, json.dumps(r.json()["detail"])), r.json()


def test_request_validation(client):
    for body, field in [
        ({"scene_id": SCENE, "prompt": "x", "n": 5000}, "n"),
        ({"scene_id": SCENE, "prompt": "x", "steps": 500}, "steps"),
        ({"scene_id": SCENE, "prompt": "x" * 400}, "prompt"),
        ({"scene_id": SCENE, "prompt": "  "}, "prompt"),
        ({"scene_id": SCENE, "prompt": "x", "bogus": 1}, "bogus"),
    ]:
        r = client.post("/detect", json=body)
        assert r.status_code == 422 and field in json.dumps(r.json()["detail"])
    assert client.post("/detect", json={"prompt": "x"}).status_code == 422
    assert client.post("/detect", json={"scene_id": "nope", "prompt": "x"}).status_code == 404


def test_oversize_uploads_are_refused(detector):
    state = ServiceState(open_source(REPO / "scenes"), detector, max_upload=10_000)
    c = TestClient(create_app(state))
    big = _npy(np.zeros((5000, 6)))
    r = c.post("/detect", files={"points": ("p.npy", big)}, data={"params": '{"prompt": "x"}'})
    assert r.status_code == 413


def test_token_required_and_compared(detector):
    state = ServiceState(open_source(REPO / "scenes"), detector, token="s3cret-token-0123456789")
    c = TestClient(create_app(state))
    assert c.get("/scenes").status_code == 401
    assert c.get("/scenes", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert c.get("/scenes", headers={"Authorization": "Bearer s3cret-token-0123456789"}).status_code == 200
    assert c.get("/").status_code == 200, "the dashboard page itself loads, then asks for the token"


def test_token_file_rules(tmp_path):
    assert read_token(None, "127.0.0.1") is None
    with pytest.raises(InputError, match="token-file"):
        read_token(None, "0.0.0.0")
    (tmp_path / "t").write_text("short")
    with pytest.raises(InputError, match="16"):
        read_token(str(tmp_path / "t"), "0.0.0.0")
    (tmp_path / "t").write_text("a-long-enough-secret-token\n")
    assert read_token(str(tmp_path / "t"), "0.0.0.0") == "a-long-enough-secret-token"


def test_reach_endpoint(client):
    P = np.eye(4)
    P[:3, :3] = np.diag([1.0, -1.0, -1.0])
    P[:3, 3] = [0.6, 0.0, 0.3]
    r = client.post("/reach", json={"poses": [P.tolist()], "T_base_camera": np.eye(4).tolist()})
    assert r.status_code == 200 and r.json()["grasps"][0]["reachable"]
    bad = np.eye(4) * 2
    assert client.post("/reach", json={"poses": [P.tolist()], "T_base_camera": bad.tolist()}).status_code == 422
    ragged = client.post("/reach", json={"poses": [[], [[]]]})  # schemathesis found this one a 500
    assert ragged.status_code == 422 and "4x4" in ragged.json()["detail"]


def test_a_405_lists_every_method_of_the_path(review_client):
    """GET and POST of one path are two routes; the Allow header must name both (schemathesis found it naming one)."""
    c, _ = review_client
    r = c.request("PUT", "/scenes/x/objects/0/review")
    assert r.status_code == 405 and set(r.headers["allow"].split(", ")) == {"GET", "POST"}


def test_request_bodies_are_strict_about_types(review_client):
    """0 is not false and "5" is not 5, as the published schema says (schemathesis found 0 accepted as a boolean)."""
    c, _ = review_client
    assert c.post("/export", json={"name": "x", "include_auto_ok": 0}).status_code == 422


@pytest.fixture(scope="module")
def review_client(detector, synth_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("api-lifted")
    lift_dataset(synth_root, out, progress=False)
    state = ServiceState(open_source(out), detector, store=ReviewStore(out / "review.sqlite"))
    return TestClient(create_app(state)), out


def test_review_and_export_endpoints(review_client):
    c, out = review_client
    sid = c.get("/scenes").json()["scenes"][0]["id"]
    rows = c.get(f"/scenes/{sid}/objects/0/review").json()["grasps"]
    assert rows[0]["status"] in ("auto_ok", "auto_rejected")
    r = c.post(f"/scenes/{sid}/objects/0/review", json={"reviewer": "ann", "accept": [0, 1], "reject": [2],
                                                         "expected": {"0": rows[0]["decision_id"]}})
    assert r.status_code == 200 and r.json()["progress"]["accepted"] == 2
    stale = c.post(f"/scenes/{sid}/objects/0/review", json={"reviewer": "bob", "reject": [0], "expected": {"0": None}})
    assert stale.status_code == 409 and "ann" in stale.json()["detail"]
    assert c.get(f"/scenes/{sid}/objects/99/review").status_code == 404
    prog = c.get("/review/progress").json()
    assert prog["overall"]["accepted"] == 2 and len(prog["scenes"]) == 3
    e = c.post("/export", json={"name": "batch-1"}).json()
    assert e["grasps"] == 2 and Path(e["out"]).is_dir() and (Path(e["out"]) / "review.json").is_file()
    assert c.post("/export", json={"name": "../escape"}).status_code == 422


def test_the_review_queue_endpoint_is_the_cli_queue(review_client):
    from annotate.review.review_queue import review_queue

    c, out = review_client
    body = c.get("/review/queue", params={"limit": 5}).json()
    assert body["queue"] == [e.to_json() for e in review_queue(ReviewStore(out / "review.sqlite"), limit=5)]
    assert body["waiting"] >= len(body["queue"]) and body["expected_errors"] >= 0
    sid = body["queue"][0]["scene"]
    assert all(e["scene"] == sid for e in c.get("/review/queue", params={"scene": sid}).json()["queue"])
    assert c.get("/review/queue", params={"limit": 0}).status_code == 422


def test_target_points_make_the_detection_grasp_that_object_and_grounding_says_so(client):
    masks = [np.load(REPO / "scenes" / "pc_mask" / f"{SCENE}_{i}.npy").astype(bool) for i in (0, 5)]
    index = np.flatnonzero(masks[1]).tolist()
    r = client.post("/detect", json={"scene_id": SCENE, "prompt": "Bring me the blue hammer", "n": 8, "steps": 3,
                                     "target_points": index})
    assert r.status_code == 200, r.text
    g = r.json()["grounding"]
    assert g == {"found": True, "confidence": 1.0, "object_points": len(index), "alternatives": [], "source": "target_points"}
    plain = client.post("/detect", json={"scene_id": SCENE, "prompt": "Bring me the blue hammer", "n": 8, "steps": 3}).json()
    assert plain["grounding"] is None, "a checkpoint without a matcher grounds nothing and says null"
    for bad, why in (({"target_points": [8192]}, "indices of the cloud"), ({"target_points": []}, "indices of the cloud"),
                     ({"target": "mask"}, "uploaded capture")):
        r = client.post("/detect", json={"scene_id": SCENE, "prompt": "x", "n": 4, "steps": 2, **bad})
        assert r.status_code == 422 and why in r.text, r.text
