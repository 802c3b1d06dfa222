"""The model card's tables: one evaluation per configuration, on the same scene-prompt pairs.

Main table (NPG at w = 0.2 vs the plain conditional model), sampling steps (DDIM 10/20/50/100,
DDPM 200), guidance scale (w = 0.1 … 2.0) and the fine-grained subset (scenes with a
same-category distractor) with two sampling seeds each, so a difference can be compared with
the seed-to-seed spread.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from model.detector import Detector
from model.evaluate import evaluate
from model.ga6d_io import Dataset

COLUMNS = ("cr", "emd", "cfr", "it_s", "target_rate", "confusion_rate")
HEADERS = ("CR ↑", "EMD ↓", "CFR ↑", "IT (s) ↓", "target ↑", "confusion ↓")


@dataclass(frozen=True)
class Run:
    table: str
    label: str
    sampler: str = "ddim"
    steps: int | None = 20
    w: float = 0.2
    npg: bool = True
    seed: int = 0
    fine_grained: bool = False


def runs(main_steps: int = 20) -> list[Run]:
    """Every configuration the card reports."""
    out = [
        Run("main", f"LGrasp6D, NPG w = 0.2 (DDIM-{main_steps})", steps=main_steps),
        Run("main", f"without NPG (DDIM-{main_steps})", steps=main_steps, npg=False),
    ]
    out += [Run("steps", f"DDIM-{s}", steps=s) for s in (10, 20, 50, 100)] + [Run("steps", "DDPM-200", sampler="ddpm", steps=None)]
    out += [Run("w", f"w = {w}", steps=main_steps, w=w) for w in (0.1, 0.2, 0.5, 1.0, 2.0)]
    for seed in (0, 1):
        out += [
            Run("fine", f"NPG w = 0.2, seed {seed}", steps=main_steps, seed=seed, fine_grained=True),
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
) -> list[tuple[Run, dict]]:
    """Evaluate each configuration; ``on_result`` sees each as it finishes (long runs print as they go)."""
    results = []
    for run in runs():
        if only and run.table not in only:
            continue
        res = evaluate(
            detector, dataset, split=split, n=64, sampler=run.sampler, steps=run.steps, w=run.w, npg=run.npg,
            seed=run.seed, max_pairs=max_pairs, fine_grained=run.fine_grained, progress=False,
        ).to_dict()
        results.append((run, res))
        if on_result:
            on_result(run, res)
    return results


def _cell(value: float | None) -> str:
    return "—" if value is None else f"{value:.4f}" if abs(value) < 10 else f"{value:.2f}"


def markdown(results: list[tuple[Run, dict]]) -> str:
    """One Markdown table per group, with the number of pairs each row used."""
    titles = {"main": "Main table", "steps": "Sampling steps (NPG, w = 0.2)", "w": "Guidance scale",
              "fine": "Fine-grained subset (same-category distractor)"}
    lines: list[str] = []
    for table, title in titles.items():
        rows = [(r, res) for r, res in results if r.table == table]
        if not rows:
            continue
        lines += [f"### {title}", "", "| configuration | " + " | ".join(HEADERS) + " | pairs |",
                  "|---|" + "---|" * (len(HEADERS) + 1)]
        for run, res in rows:
            lines.append(f"| {run.label} | " + " | ".join(_cell(res.get(c)) for c in COLUMNS) + f" | {res['pairs']} |")
        lines.append("")
    return "\n".join(lines)
