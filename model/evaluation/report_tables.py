"""The model card's tables: one evaluation per configuration, on the same scene-prompt pairs.

Every row is one evaluation, shown twice: the raw samples (the paper's protocol) and the grasps
the detection pipeline delivers. Main table (NPG at w = 0.2 vs the plain conditional model), the
delivery table (candidates K, repair, ranking by support or by the learned evaluator), sampling steps (DDIM 10/20/50/100,
DDPM 200), guidance scale (w = 0.1 … 2.0) and the fine-grained subset (scenes with a
same-category distractor) with two sampling seeds each, so a difference can be compared with
the seed-to-seed spread.
"""

from __future__ import annotations

import contextlib
import copy
import sys
from dataclasses import dataclass
from typing import Callable

from tqdm import tqdm

from model.sampling.detector import Detector
from model.defaults import DEFAULT_N, DEFAULT_OVERSAMPLE, DEFAULT_STEPS, DEFAULT_W
from model.evaluation.evaluate import EvalWorkers, eval_pairs, evaluate
from model.io.ga6d_io import Dataset
from model.sampling.guidance import FORMS, GuidanceForm, guidance_form
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest

COLUMNS = ("success_rate", "cr", "cr_twin", "emd", "emd_twin", "cfr", "target_rate", "confusion_rate", "it_s")
HEADERS = ("success ↑", "CR ↑", "CR twin ↑", "EMD ↓", "EMD twin ↓", "CFR ↑", "target ↑", "confusion ↓", "IT (s) ↓")


@dataclass(frozen=True)
class Run:
    """One configuration: a detection request's settings, and whether the pipeline ranks with the learned evaluator."""

    table: str
    label: str
    sampler: str = "ddim"
    steps: int | None = DEFAULT_STEPS
    w: float | None = None  # None: the checkpoint's scale for the form
    npg: bool = True
    form_name: str | None = None  # None: the checkpoint's form
    w_neg: float | None = None
    seed: int = 0
    fine_grained: bool = False
    oversample: int = DEFAULT_OVERSAMPLE
    repair: bool = True
    evaluator: bool = True

    def request(self) -> DetectRequest:
        return DetectRequest(prompt="-", n=DEFAULT_N, sampler=self.sampler, steps=self.steps, w=self.w, npg=self.npg,
                             form_name=self.form_name, w_neg=self.w_neg, seed=self.seed, oversample=self.oversample,
                             repair=self.repair)


TABLES = {"main": "Main table", "forms": "Guidance forms (each at its default scales)",
          "delivery": "Delivered grasps: candidates (K), repair, ranking (without NPG)",
          "steps": "Sampling steps (NPG as the checkpoint records)", "w": "Guidance scale",
          "fine": "Fine-grained subset (same-category distractor)"}  # every table the card reports, in order
SCALES = {"paper": (0.1, 0.2, 0.5, 1.0, 2.0), "cfg": (1.0, 1.25, 1.5, 2.0, 3.0), "composable": (0.5, 1.0, 1.5),
          "perp": (0.5, 1.0, 1.5), "where": (0.5, 1.0, 3.0)}  # the scale table's values per form


def runs(main_steps: int = DEFAULT_STEPS, form: GuidanceForm | None = None) -> list[Run]:
    """Every configuration the card reports; each row is evaluated once and shown raw and delivered.

    ``form`` is the checkpoint's guidance (what "NPG" means in the main, steps, scale and fine rows);
    the paper's form keeps its own rows beside it.
    """
    form = form or guidance_form()
    npg = f"NPG {form.describe()}"
    paper = dict(form_name="paper", w=DEFAULT_W)
    out = [
        Run("main", f"LGrasp6D, {npg} (DDIM-{main_steps})", steps=main_steps),
        Run("main", f"paper's form, NPG paper w={DEFAULT_W:g} (DDIM-{main_steps})", steps=main_steps, **paper),
        Run("main", f"without NPG (DDIM-{main_steps})", steps=main_steps, npg=False),
    ]
    out += [Run("forms", f"NPG {guidance_form(name).describe()}", steps=main_steps, form_name=name) for name in FORMS]
    out += [
        Run("delivery", "K = 1, no repair, support", npg=False, oversample=1, repair=False, evaluator=False),
        Run("delivery", "K = 1, repair, support", npg=False, oversample=1, evaluator=False),
        Run("delivery", "K = 2, repair, support", npg=False, oversample=2, evaluator=False),
        Run("delivery", f"K = {DEFAULT_OVERSAMPLE}, repair, support", npg=False, evaluator=False),
        Run("delivery", "K = 2, repair, evaluator", npg=False, oversample=2),
        Run("delivery", f"K = {DEFAULT_OVERSAMPLE}, repair, evaluator", npg=False),
    ]
    out += [Run("steps", f"DDIM-{s}", steps=s) for s in (10, 20, 50, 100)] + [Run("steps", "DDPM-200", sampler="ddpm", steps=None)]
    out += [Run("w", f"{form.name} w = {w:g}", steps=main_steps, form_name=form.name, w=w, w_neg=form.w_neg)
            for w in SCALES[form.name]]
    for seed in (0, 1):
        out += [
            Run("fine", f"{npg}, seed {seed}", steps=main_steps, seed=seed, fine_grained=True),
            Run("fine", f"paper w={DEFAULT_W:g}, seed {seed}", steps=main_steps, seed=seed, fine_grained=True, **paper),
            Run("fine", f"without NPG, seed {seed}", steps=main_steps, npg=False, seed=seed, fine_grained=True),
        ]
    return out


def run_all(
    detector: Detector,
    dataset: Dataset,
    split: str = "all",
    max_pairs: int | None = None,
    only: set[str] | None = None,
    on_result: Callable[[Run, dict], None] | None = None,
    workers: EvalWorkers | None = None,
    progress: bool = False,
) -> list[tuple[Run, dict]]:
    """Evaluate each configuration; ``on_result`` sees each as it finishes (long runs print as they go).

    ``workers``: the pairs scored by worker processes or on Ray (:func:`evaluate`), one set of workers for the whole
    job (the model loads once per worker); the tables are those of one process. ``progress``: one bar over every
    configuration's pairs."""
    chosen = [run for run in runs(form=detector.default_form) if not only or run.table in only]
    pairs = {fine: len(eval_pairs(dataset, split, fine_grained=fine, max_pairs=max_pairs)[0])  # the bar's total, read once
             for fine in {run.fine_grained for run in chosen}}
    total = sum(pairs[run.fine_grained] for run in chosen)
    with_evaluator = Pipeline(detector)
    plain = Pipeline(copy.copy(detector))
    plain.detector.evaluator = None
    results = []
    with contextlib.ExitStack() as stack:
        pool = None if workers is None else stack.enter_context(workers.pool())
        bar = stack.enter_context(tqdm(total=total, desc="tables", unit="pair", file=sys.stderr, disable=not progress))
        for k, run in enumerate(chosen):
            bar.set_postfix_str(f"configuration {k + 1}/{len(chosen)}: {run.label}")
            res = evaluate(
                detector, dataset, split=split, request=run.request(), max_pairs=max_pairs, fine_grained=run.fine_grained,
                progress=False, pipeline=with_evaluator if run.evaluator else plain, pool=pool,
                on_pair=lambda _record: bar.update(1),
            ).to_dict()
            results.append((run, res))
            if on_result:
                on_result(run, res)
    return results


def _cell(value: float | None) -> str:
    return "—" if value is None else f"{value:.4f}" if abs(value) < 10 else f"{value:.2f}"


def markdown(results: list[tuple[Run, dict]]) -> str:
    """One Markdown table per group: each configuration's raw samples (the paper's protocol) and delivered grasps."""
    lines: list[str] = []
    for table, title in TABLES.items():
        rows = [(r, res) for r, res in results if r.table == table]
        if not rows:
            continue
        lines += [f"### {title}", "", "| configuration | grasps | " + " | ".join(HEADERS) + " | pairs |",
                  "|---|---|" + "---|" * (len(HEADERS) + 1)]
        for run, res in rows:
            for kind, values in (("raw", res["raw"]), ("delivered", res)):
                if kind == "raw" and table == "delivery" and run is not rows[0][0]:
                    continue  # the delivery rows share one raw sample: shown once
                lines.append(f"| {run.label} | {kind} | " + " | ".join(_cell(values.get(c)) for c in COLUMNS) + f" | {res['pairs']} |")
        lines.append("")
    return "\n".join(lines)
