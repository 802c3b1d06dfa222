"""The viewer's handlers driven in-process on a real viser server (no browser)."""

import json
import shutil
import threading
from pathlib import Path

import numpy as np
import pytest
import viser

from app.clouds.scene_sources import open_source
from app.viewer.result import DetectSettings
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from model.sampling.detector import Detector
from model.sampling.plan import resolve_form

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
def tab(server, detector):
    s = ViewerTab(ViewerSession(server, open_source(REPO / "scenes"), detector))
    yield s
    s.session.cancel()
    s.session.wait()


def test_the_guidance_checkbox_starts_at_the_checkpoints_choice(tab, detector):
    assert tab.prompt.npg.value is detector.default_npg


def test_the_sliders_span_the_request_bounds_of_model_defaults(tab):
    """The viewer offers what a request may ask (model/defaults.py, the API's bounds too), no more and no less."""
    from model.defaults import MAX_GRASPS, MAX_GRASPS_SHOWN, MAX_SEED, MAX_STEPS, MAX_W

    p = tab.prompt
    assert (p.steps.max, p.w.max, p.w_neg.max, p.seed.max) == (MAX_STEPS, MAX_W, MAX_W, MAX_SEED)
    assert p.n_slider.max == MAX_GRASPS_SHOWN <= MAX_GRASPS


def test_opens_the_first_scene_with_its_prompts(tab):
    assert tab.session.scene.id == "synth-0-000000"
    assert tab.scenes.dropdown.value == "synth-0-000000"
    assert list(tab.scenes.quick_prompts.options) == tab.session.scene.prompts
    assert "8192 points" in tab.scenes.info.content


def test_detect_draws_ranked_grippers_with_checks_and_metrics(tab):
    tab.prompt.npg.value = True  # the learned negative is reported with guidance on
    prompt = tab.session.scene.prompts[1]
    tab.prompt.n_slider.value = 16
    tab.prompt.prompt.value = prompt  # Enter in the text box detects
    result = tab.session.wait()
    assert result is not None and result.detection.poses.shape == (16, 4, 4)
    assert result.target == 1, "a scene prompt is scored against its own object"
    assert {"cr", "emd", "cfr", "target_rate", "confusion_rate"} <= set(result.metrics)
    labels = [result.checks.label(int(i)) for i in result.order]
    first_collision = labels.index("collision") if "collision" in labels else len(labels)
    assert all(lab == "collision" for lab in labels[first_collision:]), "collisions rank last"
    assert "CFR" in tab.results.readout.content and "encode" in tab.results.readout.content
    assert "nearest to" in tab.results.readout.content, "the learned negative is compared with the scene prompts"
    assert tab.session.pick(int(result.order[0]))
    info = tab.results.grasp_info.content
    assert "rank 1" in info and "width" in info


def test_toggling_npg_and_w_resamples_with_the_same_seed(tab):
    tab.prompt.n_slider.value = 8
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    start = bool(tab.prompt.npg.value)
    first = tab.session.wait().detection.poses.copy()
    tab.prompt.npg.value = not start
    flipped = tab.session.wait()
    assert flipped.settings.npg is (not start) and not np.allclose(flipped.detection.poses, first)
    tab.prompt.npg.value = start
    assert np.allclose(tab.session.wait().detection.poses, first), "same settings and seed give the same grasps"
    tab.prompt.w.value = 1.0
    changed = tab.session.wait()
    assert changed.settings.w == 1.0 and not np.allclose(changed.detection.poses, first)
    tab.prompt.w.value = 0.2
    assert np.allclose(tab.session.wait().detection.poses, first)


def test_compare_draws_both_sets(tab):
    tab.prompt.n_slider.value = 8
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    tab.session.wait()
    tab.prompt.compare.value = True
    result = tab.session.wait()
    assert result.compare is not None and result.compare.poses.shape == (8, 4, 4)
    assert tab.results.compared.shown


@pytest.fixture
def denoiser_calls(monkeypatch):
    """The batch size of every call to the denoiser (one per sampler step), and an event set by the first."""
    from model.network.network import LGrasp6DNet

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


def test_a_new_request_cancels_the_one_in_flight(tab, denoiser_calls):
    calls, started = denoiser_calls
    tab.prompt.prompt.value = ""
    slow = DetectSettings(prompt=tab.session.scene.prompts[0], n=64, sampler="ddpm")
    assert tab.session.detect(slow)
    first_job = tab.session._job
    assert started.wait(60), "the slow detection never reached the sampler"
    fast = DetectSettings(prompt=tab.session.scene.prompts[1], n=8, steps=5)
    assert tab.session.detect(fast)
    result = tab.session.wait()
    assert first_job.cancel.is_set()
    first_job.done.result(30)
    assert first_job.done.done()
    assert result.settings == fast
    slow_batch = calls[0]
    slow_steps = sum(1 for b in calls if b == slow_batch)
    assert 1 <= slow_steps < DDPM_STEPS, f"the cancelled detection ran {slow_steps} of {DDPM_STEPS} steps: it was not stopped"
    assert len(calls) - slow_steps >= 5, "the new request's own 5 steps ran"


def test_cancel_stops_without_a_result(tab, denoiser_calls):
    calls, started = denoiser_calls
    tab.session.detect(DetectSettings(prompt="grasp the mug", sampler="ddpm", n=64))
    job = tab.session._job
    assert started.wait(60), "the detection never reached the sampler"
    tab.session.cancel()
    job.done.result(30)
    assert job.done.done() and tab.session.result is None
    assert 1 <= len(calls) < DDPM_STEPS, f"{len(calls)} of {DDPM_STEPS} steps ran after cancel: sampling was not stopped"


def test_typed_prompt_not_in_the_scene_still_detects(tab):
    tab.prompt.n_slider.value = 4
    tab.prompt.prompt.value = "something blue and round"
    result = tab.session.wait()
    assert result is not None and result.detection.poses.shape == (4, 4, 4)
    assert "cfr" in result.metrics


def test_export_json_and_npz_hold_the_ranked_list(tab):
    tab.prompt.n_slider.value = 6
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    result = tab.session.wait()
    name, data = tab.results.export("json")
    payload = json.loads(data)
    assert name.endswith(".json") and [g["rank"] for g in payload["grasps"]] == list(range(1, 7))
    assert payload["grasps"][0]["index"] == int(result.order[0])
    name, data = tab.results.export("npz")
    import io

    npz = np.load(io.BytesIO(data))
    assert np.allclose(npz["poses"][0], result.detection.poses[result.order[0]])


def test_bad_scene_shows_a_message_and_keeps_working(tmp_path, server, detector):
    for kind in ("pc", "pc_mask", "grasp", "grasp_prompt"):
        shutil.copytree(REPO / "scenes" / kind, tmp_path / kind)
    (tmp_path / "pc" / "synth-0-000001.npy").write_bytes(b"\x93NUMPY truncated")
    s = ViewerTab(ViewerSession(server, open_source(tmp_path), detector))
    assert not s.session.load_scene("synth-0-000001")
    assert "Could not open" in s.scenes.info.content and "synth-0-000001" in s.scenes.info.content
    assert s.session.scene.id == "synth-0-000000", "the last good scene stays"
    s.scenes.step(+1)  # next after the good one is the broken one: message, no crash
    assert s.session.load_scene("synth-0-000002") and s.session.scene.id == "synth-0-000002"


def test_two_sessions_keep_their_own_prompt_state(server, detector):
    source = open_source(REPO / "scenes")
    lock = threading.Lock()
    a = ViewerTab(ViewerSession(server, source, detector, lock))
    b = ViewerTab(ViewerSession(server, source, detector, lock))
    b.scenes.step(+1)
    a.prompt.n_slider.value, b.prompt.n_slider.value = 4, 5
    a.prompt.prompt.value = a.session.scene.prompts[0]
    b.prompt.prompt.value = b.session.scene.prompts[0]
    ra, rb = a.session.wait(), b.session.wait()
    assert ra.settings.prompt != rb.settings.prompt and ra.detection.poses.shape[0] == 4 and rb.detection.poses.shape[0] == 5
    assert a.session.scene.id != b.session.scene.id


def test_without_a_model_the_viewer_still_browses(server):
    s = ViewerTab(ViewerSession(server, open_source(REPO / "scenes"), None, detector_error="no checkpoint"))
    assert s.session.scene is not None
    assert not s.session.detect(DetectSettings(prompt="grasp the mug"))
    assert "No model loaded" in s.results.readout.content


def test_partial_real_samples_open_at_the_first_scene_with_a_cloud(server, detector, samples_root):
    source = open_source(samples_root)
    s = ViewerTab(ViewerSession(server, source, detector))
    assert s.session.scene is not None and s.session.scene.points.shape[1] == 6
    no_cloud = next(i for i in source.scene_ids() if not source.dataset.files(i).pc)
    assert not s.session.load_scene(no_cloud) and "no point cloud" in s.scenes.info.content


def test_readout_shows_raw_beside_delivered_and_the_raw_box_returns_plain_samples(tab):
    prompt = tab.session.scene.prompts[0]
    tab.prompt.n_slider.value = 8
    tab.prompt.steps.value = 3
    tab.prompt.prompt.value = prompt
    delivered = tab.session.wait()
    text = tab.results.readout.content
    assert "**8 grasps delivered** from 32 samples" in text and "delivered: success" in text and "raw: success" in text
    assert len(delivered.delivery.raw.widths) == 32
    assert delivered.order.tolist() == list(range(8)), "the pipeline's order is the order shown"
    tab.prompt.raw.value = True  # re-samples the same prompt and seed
    raw = tab.session.wait()
    assert raw is not delivered and raw.settings.raw
    assert "**8 raw samples**" in tab.results.readout.content
    plain = tab.session.detector.detect(tab.session.scene.points, prompt, n=8, steps=3, seed=0, npg=raw.delivery.npg)
    np.testing.assert_allclose(raw.detection.poses, plain.poses)


def test_the_guidance_form_dropdown_resamples_with_the_forms_own_scales(tab, detector):
    tab.prompt.n_slider.value = 8
    tab.prompt.steps.value = 3
    tab.prompt.npg.value = True
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    first = tab.session.wait()
    assert first.settings.form_name == detector.default_form.name
    tab.prompt.form.value = "composable"  # re-samples, same seed
    other = tab.session.wait()
    want = resolve_form(detector.traits, "composable")
    assert other.settings.form_name == "composable" and other.settings.w == want.w and other.settings.w_neg == want.w_neg
    assert tab.prompt.w_neg.visible and "NPG composable" in tab.results.readout.content
    assert not np.allclose(other.detection.poses, first.detection.poses)
    tab.prompt.compare.value = True  # the same seed without guidance beside it
    both = tab.session.wait()
    assert both.compare is not None and tab.results.compared.shown
    tab.prompt.compare.value = False
    tab.prompt.form.value = detector.default_form.name
    again = tab.session.wait()
    assert not tab.prompt.w_neg.visible and tab.prompt.w.value == detector.default_form.w
    np.testing.assert_allclose(again.detection.poses, first.detection.poses)


def test_a_segmenting_checkpoint_shows_its_segmentation(server, tmp_path):
    import torch

    from model.io.checkpoint import save_checkpoint
    from model.network.network import LGrasp6DNet

    torch.manual_seed(0)
    cfg = {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized", "anchor": "mixture", "local_tokens": True,
           "representation": "centred", "segment": True}
    net = LGrasp6DNet(384, local_tokens=True, anchor="mixture", segment=True)
    torch.nn.init.constant_(net.seg_bias, 0.5)  # a random head that gives some points p > 0.5
    seg = Detector.from_checkpoint(save_checkpoint(tmp_path / "seg.pt", net.state_dict(), cfg, "minilm"), device="cpu")
    tab = ViewerTab(ViewerSession(server, open_source(REPO / "scenes"), seg))
    assert tab.results.show_segment.disabled, "nothing to show before a detection"
    tab.prompt.n_slider.value = 8
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    result = tab.session.wait()
    assert result.delivery.segment.shape == (len(tab.session.scene.points),)
    assert not tab.results.show_segment.disabled and tab.results._segment_node is None
    tab.results.show_segment.value = True
    assert tab.results._segment_node is not None
    tab.results.show_segment.value = False
    assert tab.results._segment_node is None


def test_the_first_rounds_grippers_show_early_then_give_way_to_the_result(tab):
    """Progressive results: the first round's checked grippers, with a readout naming the stage, then the final result."""
    seen = []
    tab.session.subscribe("first", lambda r: seen.append(("first", r, tab.results.readout.content, tab.results.first.shown)))
    tab.session.subscribe("result", lambda r: seen.append(("result", r, None, None)))
    tab.prompt.n_slider.value = 8
    tab.prompt.prompt.value = tab.session.scene.prompts[0]
    final = tab.session.wait()
    assert [kind for kind, *_ in seen] == ["first", "result"]
    _, early, readout, drawn = seen[0]
    assert drawn, "the first round's grippers are drawn"
    assert early.delivery.stage.startswith("first 8 of ") and "first look" in readout and "refining" in readout
    assert len(early.delivery.widths) == 8 and early.metrics == {}, "an early result is checked, not scored"
    assert not tab.results.first.shown, "the final grippers replace the early ones"
    assert "first 8 were shown at" in tab.results.readout.content
    assert final.delivery.stage == "" and final.metrics
