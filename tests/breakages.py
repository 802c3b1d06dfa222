"""Deliberate breakages of the product, applied from outside its source, to show that a test can fail.

A pytest plugin: ``LGRASP6D_BREAK=NAME PYTHONPATH=tests python -m pytest -p breakages TESTS``. It
replaces one function (or reading of one file) before any test module is imported, and the tests
that guard that behaviour must then fail. The audit of issue 36 lists each breakage beside the
test that catches it; none of them edits a product file.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import types
from pathlib import Path

import numpy as np


def _patch(module: str, name: str, value) -> None:
    setattr(importlib.import_module(module), name, value)


def review_queue_divides_by_zero() -> None:
    """``GET /review/queue`` raises (a server error) on every request."""
    def broken(*args, **kwargs):
        return 1 / 0
    _patch("app.api.routers.review", "review_queue", broken)


def accept_rest_never() -> None:
    """"Accept the rest of this object" is never offered."""
    from annotate.review.review_queue import ErrorsLeft
    ErrorsLeft.accept_rest_ok = property(lambda self: False)


def grasp_success_never() -> None:
    """Every candidate is labelled a failure."""
    def never(points, masks, target, poses, widths, *args, **kwargs):
        return np.zeros(len(widths), bool)
    _patch("model.evaluation.metrics", "grasp_success", never)
    _patch("model.training.evaluator_data", "grasp_success", never)


def simulated_review_never_accepts() -> None:
    """The export simulation leaves every undecided grasp waiting (counts still add up)."""
    from annotate.review import queue_measure
    real = queue_measure.simulate_review

    def broken(store, planted, share=0.25):
        sim = real(store, planted, share)
        return queue_measure.ExportSimulation(sim.decided, 0, sim.left_waiting + sim.accepted_rest, 0,
                                              sim.objects_left + sim.objects_accepted, 0)
    queue_measure.simulate_review = broken


def ga6d_io_without_errstate() -> None:
    """``model/io/ga6d_io.py`` without its ``np.errstate`` guards (a singular rotation warns again)."""
    module = importlib.import_module("model.io.ga6d_io")
    proxy = types.ModuleType("numpy-without-errstate")
    proxy.__dict__.update(np.__dict__)
    proxy.errstate = lambda **kwargs: contextlib.nullcontext()
    module.np = proxy


def select_in_rect_flips_v() -> None:
    """The Label mode's box selection reads the image upside down."""
    from annotate.labels import labels
    real = labels.project

    def flipped(*args, **kwargs):
        uv, front = real(*args, **kwargs)
        return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]), front
    labels.project = flipped


def label_panel_imports_annotate_panel() -> None:
    """``app/viewer/panels/label_panel.py`` reads as if it imported another panel."""
    real = Path.read_text

    def read_text(self, *args, **kwargs):
        text = real(self, *args, **kwargs)
        return text + "\nimport app.viewer.panels.annotate_panel\n" if self.name == "label_panel.py" else text
    Path.read_text = read_text


def target_rate_negative() -> None:
    """The target rate comes out as -7."""
    def broken(*args, **kwargs):
        return -7.0
    _patch("model.evaluation.metrics", "target_rate", broken)
    _patch("model.evaluation.evaluate", "target_rate", broken)  # it imported the name


def fingers_never_hit() -> None:
    """The gripper's finger prisms never hold a point (the stem and bar still do)."""
    from model.geometry import gripper
    real = gripper._marker_hits

    def broken(*args, **kwargs):
        m, p, part = real(*args, **kwargs)
        keep = part != 3
        return m[keep], p[keep], part[keep]
    gripper._marker_hits = broken


def threads_ignore_load() -> None:
    """Torch always gets every core, whatever else runs (the collapse beside a busy process comes back)."""
    from model import threads
    threads.torch_threads = lambda others=None, n_cores=None: n_cores or threads.cores()


def queue_head_drops_unscored() -> None:
    """The store-wide queue's head forgets the grasps without a doubt score."""
    from annotate.review import queue_head
    real = queue_head.by_doubt

    def broken(store, limit, offset=0):
        return [g for g in real(store, limit, offset) if g.doubt is not None]
    queue_head.by_doubt = broken


def import_forgets_export_decisions() -> None:
    """``review --init`` on an export does not restore its review.json decisions."""
    _patch("annotate.review.ga6d_import", "exported_decisions", lambda root: {})


def first_round_never_shown() -> None:
    """The pipeline never hands the viewer its first round early."""
    from model.sampling import candidates
    _patch("model.sampling.pipeline", "sample_rounds", lambda plan: [(0, plan.samples)])
    candidates.sample_rounds = lambda plan: [(0, plan.samples)]


def prompts_encoded_in_batches() -> None:
    """MiniLM embeds a list of prompts as one padded batch, on the caller's threads (a row depends on its batch)."""
    from model.network.text_encoder import MiniLMEncoder

    def batched(self, prompts):
        return self._model.encode(prompts, batch_size=64, convert_to_tensor=True, show_progress_bar=False,
                                  normalize_embeddings=True)
    MiniLMEncoder._encode = batched


def tables_pool_per_configuration() -> None:
    """``tables`` on workers starts a fresh set of workers (each loading the model) for every configuration."""
    from model.evaluation import report_tables

    real = report_tables.evaluate

    def own_pool(*args, pool=None, **kwargs):
        if pool is None:
            return real(*args, **kwargs)
        with pool.init_args[0].pool() as fresh:  # the EvalWorkers the job's pool was made from
            return real(*args, pool=fresh, **kwargs)
    report_tables.evaluate = own_pool


def unmatched_prompts_sample_the_models_own_guess() -> None:
    """A prompt the matcher does not find is sampled where the segmentation head points, not on the best proposal."""
    _patch("model.defaults", "SAMPLE_ON_BEST_GUESS", False)


def grounded_objects_drawn_by_the_words_alone() -> None:
    """A grounded object's candidates are all drawn with the prompt's words (none by the anchor alone)."""
    _patch("model.defaults", "GROUNDED_NEUTRAL_SHARE", 0.0)


BREAKAGES = {f.__name__: f for f in (review_queue_divides_by_zero, accept_rest_never, grasp_success_never,
                                      simulated_review_never_accepts, ga6d_io_without_errstate, select_in_rect_flips_v,
                                      label_panel_imports_annotate_panel, target_rate_negative, fingers_never_hit,
                                      threads_ignore_load, queue_head_drops_unscored, import_forgets_export_decisions,
                                      first_round_never_shown, prompts_encoded_in_batches,
                                      tables_pool_per_configuration, unmatched_prompts_sample_the_models_own_guess,
                                      grounded_objects_drawn_by_the_words_alone)}


def pytest_configure(config) -> None:
    name = os.environ.get("LGRASP6D_BREAK")
    if name is None:
        raise SystemExit(f"breakages: set LGRASP6D_BREAK to one of {', '.join(BREAKAGES)}")
    if name not in BREAKAGES:
        raise SystemExit(f"breakages: unknown LGRASP6D_BREAK={name!r}; one of {', '.join(BREAKAGES)}")
    BREAKAGES[name]()
    print(f"breakages: {name} applied")
