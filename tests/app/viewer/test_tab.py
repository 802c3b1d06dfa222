"""The viewer's handlers driven in-process on a real viser server (no browser)."""

import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
import viser

from app.scene_sources import open_source
from app.viewer.session import DetectSettings, ViewerSession
from model.detector import Detector

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def detector(ckpt):
    return Detector.from_checkpoint(ckpt, device="cpu")


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def session(server, detector):
    s = ViewerSession(server, open_source(REPO / "scenes"), detector)
    yield s
    s.cancel()
    s.wait()


def test_the_guidance_checkbox_starts_at_the_checkpoints_choice(session, detector):
    assert session.npg.value is detector.default_npg


def test_opens_the_first_scene_with_its_prompts(session):
    assert session.scene.id == "synth-0-000000"
    assert session.scene_dropdown.value == "synth-0-000000"
    assert list(session.quick_prompts.options) == session.scene.prompts
    assert "8192 points" in session.scene_info.content


def test_detect_draws_ranked_grippers_with_checks_and_metrics(session):
    session.npg.value = True  # the learned negative is reported with guidance on
    prompt = session.scene.prompts[1]
    session.n_slider.value = 16
    session.prompt.value = prompt  # Enter in the text box detects
    result = session.wait()
    assert result is not None and result.detection.poses.shape == (16, 4, 4)
    assert result.target == 1, "a scene prompt is scored against its own object"
    assert {"cr", "emd", "cfr", "target_rate", "confusion_rate"} <= set(result.metrics)
    labels = [result.checks.label(int(i)) for i in result.order]
    first_collision = labels.index("collision") if "collision" in labels else len(labels)
    assert all(lab == "collision" for lab in labels[first_collision:]), "collisions rank last"
    assert "CFR" in session.readout.content and "encode" in session.readout.content
    assert "nearest to" in session.readout.content, "the learned negative is compared with the scene prompts"
    info = session.select_grasp(int(result.order[0]))
    assert "rank 1" in info and "width" in info


def test_toggling_npg_and_w_resamples_with_the_same_seed(session):
    session.n_slider.value = 8
    session.prompt.value = session.scene.prompts[0]
    start = bool(session.npg.value)
    first = session.wait().detection.poses.copy()
    session.npg.value = not start
    flipped = session.wait()
    assert flipped.settings.npg is (not start) and not np.allclose(flipped.detection.poses, first)
    session.npg.value = start
    assert np.allclose(session.wait().detection.poses, first), "same settings and seed give the same grasps"
    session.w.value = 1.0
    changed = session.wait()
    assert changed.settings.w == 1.0 and not np.allclose(changed.detection.poses, first)
    session.w.value = 0.2
    assert np.allclose(session.wait().detection.poses, first)


def test_compare_draws_both_sets(session):
    session.n_slider.value = 8
    session.prompt.value = session.scene.prompts[0]
    session.wait()
    session.compare.value = True
    result = session.wait()
    assert result.compare is not None and result.compare.poses.shape == (8, 4, 4)
    assert "/world/grasps/compare" in session._grasp_handles


@pytest.fixture
def denoiser_calls(monkeypatch):
    """The batch size of every call to the denoiser (one per sampler step), and an event set by the first."""
    from model.network import LGrasp6DNet

    calls: list[int] = []
    started = threading.Event()
    real = LGrasp6DNet.predict_noise

    def counting(self, g_t, *args, **kwargs):
        calls.append(int(g_t.shape[-2]))  # grasps in the batch: tells one job's steps from another's
        started.set()
        return real(self, g_t, *args, **kwargs)

    monkeypatch.setattr(LGrasp6DNet, "predict_noise", counting)
    return calls, started


DDPM_STEPS = 200  # the tiny checkpoint's T: a DDPM detection asks for this many denoiser steps


def test_a_new_request_cancels_the_one_in_flight(session, denoiser_calls):
    calls, started = denoiser_calls
    session.prompt.value = ""
    slow = DetectSettings(prompt=session.scene.prompts[0], n=64, sampler="ddpm")
    assert session.detect(slow)
    first_job = session._job
    assert started.wait(60), "the slow detection never reached the sampler"
    fast = DetectSettings(prompt=session.scene.prompts[1], n=8, steps=5)
    assert session.detect(fast)
    result = session.wait()
    assert first_job.cancel.is_set()
    first_job.done.result(30)
    assert first_job.done.done()
    assert result.settings == fast
    slow_batch = calls[0]
    slow_steps = sum(1 for b in calls if b == slow_batch)
    assert 1 <= slow_steps < DDPM_STEPS, f"the cancelled detection ran {slow_steps} of {DDPM_STEPS} steps: it was not stopped"
    assert len(calls) - slow_steps >= 5, "the new request's own 5 steps ran"


def test_cancel_stops_without_a_result(session, denoiser_calls):
    calls, started = denoiser_calls
    session.detect(DetectSettings(prompt="grasp the mug", sampler="ddpm", n=64))
    job = session._job
    assert started.wait(60), "the detection never reached the sampler"
    session.cancel()
    job.done.result(30)
    assert job.done.done() and session.result is None
    assert 1 <= len(calls) < DDPM_STEPS, f"{len(calls)} of {DDPM_STEPS} steps ran after cancel: sampling was not stopped"


def test_typed_prompt_not_in_the_scene_still_detects(session):
    session.n_slider.value = 4
    session.prompt.value = "something blue and round"
    result = session.wait()
    assert result is not None and result.detection.poses.shape == (4, 4, 4)
    assert "cfr" in result.metrics


def test_export_json_and_npz_hold_the_ranked_list(session):
    session.n_slider.value = 6
    session.prompt.value = session.scene.prompts[0]
    result = session.wait()
    name, data = session.export("json")
    payload = json.loads(data)
    assert name.endswith(".json") and [g["rank"] for g in payload["grasps"]] == list(range(1, 7))
    assert payload["grasps"][0]["index"] == int(result.order[0])
    name, data = session.export("npz")
    import io

    npz = np.load(io.BytesIO(data))
    assert np.allclose(npz["poses"][0], result.detection.poses[result.order[0]])


def test_bad_scene_shows_a_message_and_keeps_working(tmp_path, server, detector):
    for kind in ("pc", "pc_mask", "grasp", "grasp_prompt"):
        shutil.copytree(REPO / "scenes" / kind, tmp_path / kind)
    (tmp_path / "pc" / "synth-0-000001.npy").write_bytes(b"\x93NUMPY truncated")
    s = ViewerSession(server, open_source(tmp_path), detector)
    assert not s.load_scene("synth-0-000001")
    assert "Could not open" in s.scene_info.content and "synth-0-000001" in s.scene_info.content
    assert s.scene.id == "synth-0-000000", "the last good scene stays"
    s.step_scene(+1)  # next after the good one is the broken one: message, no crash
    assert s.load_scene("synth-0-000002") and s.scene.id == "synth-0-000002"


def test_two_sessions_keep_their_own_prompt_state(server, detector):
    source = open_source(REPO / "scenes")
    lock = threading.Lock()
    a = ViewerSession(server, source, detector, lock)
    b = ViewerSession(server, source, detector, lock)
    b.step_scene(+1)
    a.n_slider.value, b.n_slider.value = 4, 5
    a.prompt.value = a.scene.prompts[0]
    b.prompt.value = b.scene.prompts[0]
    ra, rb = a.wait(), b.wait()
    assert ra.settings.prompt != rb.settings.prompt and ra.detection.poses.shape[0] == 4 and rb.detection.poses.shape[0] == 5
    assert a.scene.id != b.scene.id


def test_without_a_model_the_viewer_still_browses(server):
    s = ViewerSession(server, open_source(REPO / "scenes"), None, detector_error="no checkpoint")
    assert s.scene is not None
    assert not s.detect(DetectSettings(prompt="grasp the mug"))
    assert "No model loaded" in s.readout.content


def test_partial_real_samples_open_at_the_first_scene_with_a_cloud(server, detector, samples_root):
    source = open_source(samples_root)
    s = ViewerSession(server, source, detector)
    assert s.scene is not None and s.scene.points.shape[1] == 6
    no_cloud = next(i for i in source.scene_ids() if not source.dataset.files(i).pc)
    assert not s.load_scene(no_cloud) and "no point cloud" in s.scene_info.content


def test_readout_shows_raw_beside_delivered_and_the_raw_box_returns_plain_samples(session):
    prompt = session.scene.prompts[0]
    session.n_slider.value = 8
    session.steps.value = 3
    session.prompt.value = prompt
    delivered = session.wait()
    text = session.readout.content
    assert "**8 grasps delivered** from 32 samples" in text and "delivered: success" in text and "raw: success" in text
    assert len(delivered.delivery.raw.widths) == 32
    assert delivered.order.tolist() == list(range(8)), "the pipeline's order is the order shown"
    session.raw.value = True  # re-samples the same prompt and seed
    raw = session.wait()
    assert raw is not delivered and raw.settings.raw
    assert "**8 raw samples**" in session.readout.content
    plain = session.detector.detect(session.scene.points, prompt, n=8, steps=3, seed=0, npg=raw.delivery.npg)
    np.testing.assert_allclose(raw.detection.poses, plain.poses)
