"""Fuzzing every API body: each request is answered (2xx, or 4xx naming the problem), never a 500."""

from __future__ import annotations

import json
import os
from pathlib import Path
from urllib.parse import quote

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.api.service import ServiceState, create_app
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA
from app.ik.robot import load_robot
from app.clouds.scene_sources import open_source
from model.sampling.detector import Detector

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = int(os.environ.get("LGRASP6D_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
ALLOWED = {200, 404, 409, 413, 422, 503}

scalars = st.one_of(st.none(), st.booleans(), st.integers(-3, 6), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=12))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
                      max_leaves=12)
DETECT_KEYS = ["scene_id", "prompt", "n", "sampler", "steps", "w", "npg", "negatives", "seed", "extra"]


@pytest.fixture(scope="module")
def client(ckpt):
    state = ServiceState(open_source(REPO / "scenes"), Detector.from_checkpoint(ckpt), robot=load_robot(),
                         T_base_camera=DEFAULT_T_BASE_CAMERA)
    return TestClient(create_app(state), raise_server_exceptions=False)


@st.composite
def detect_bodies(draw):
    body = {}
    for key in draw(st.lists(st.sampled_from(DETECT_KEYS), max_size=len(DETECT_KEYS), unique=True)):
        if key == "scene_id":
            body[key] = draw(st.one_of(st.just("synth-0-000000"), values))
        elif key == "prompt":
            body[key] = draw(st.one_of(st.text(max_size=20), values))
        elif key == "sampler":
            body[key] = draw(st.one_of(st.sampled_from(["ddim", "ddpm"]), values))
        else:
            body[key] = draw(values)
    return body


def test_fuzz_detect_json(client):
    @FUZZ
    @given(body=detect_bodies())
    def run(body):
        body.setdefault("n", 2) if isinstance(body.get("n"), int) else None
        if body.get("sampler") == "ddpm":
            body["n"] = 1
        r = client.post("/detect", content=json.dumps(body, allow_nan=True), headers={"content-type": "application/json"})
        assert r.status_code in ALLOWED, (r.status_code, r.text)

    run()


def test_fuzz_raw_bodies_and_multipart(client):
    @FUZZ
    @given(raw=st.binary(max_size=200), ctype=st.sampled_from(["application/json", "multipart/form-data; boundary=x", "text/plain"]),
           part=st.sampled_from(["points", "depth", "rgb", "mask", "params", "intrinsics"]), blob=st.binary(max_size=300))
    def run(raw, ctype, part, blob):
        r = client.post("/detect", content=raw, headers={"content-type": ctype})
        assert r.status_code in ALLOWED | {400}, (r.status_code, r.text)
        files = {part: ("f.npy" if part != "depth" else "d.png", blob)}
        r = client.post("/detect", files=files, data={"params": json.dumps({"prompt": "x", "n": 2, "steps": 2})})
        assert r.status_code in ALLOWED | {400}, (r.status_code, r.text)

    run()


def test_fuzz_reach_review_export(client):
    @FUZZ
    @given(body=values, path=st.sampled_from(["/reach", "/export", "/scenes/synth-0-000000/objects/0/review"]))
    def run(body, path):
        r = client.post(path, content=json.dumps(body, allow_nan=True), headers={"content-type": "application/json"})
        assert r.status_code in ALLOWED, (r.status_code, r.text)

    run()


def test_fuzz_query_parameters(client):
    @FUZZ
    @given(offset=st.text(max_size=6), limit=st.text(max_size=6), fmt=st.text(max_size=5), sid=st.text(max_size=30))
    def run(offset, limit, fmt, sid):
        assert client.get("/scenes", params={"offset": offset, "limit": limit}).status_code in ALLOWED
        path = f"/scenes/{quote(sid, safe='')}/points"
        assert client.get(path, params={"format": fmt}).status_code in ALLOWED | {405}

    run()
