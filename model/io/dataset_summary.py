"""Counts and problems of a Grasp-Anything-6D dataset: what ``lgrasp6d info`` reports."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable

from model.io.ga6d_io import Dataset


@dataclass
class DatasetSummary:
    """What a dataset holds, file by file, and every file that could not be used."""

    root: str
    layout: dict[str, str]
    scenes: int = 0
    complete_scenes: int = 0
    point_clouds: int = 0
    masks: int = 0
    grasp_files: int = 0
    grasps: int = 0
    prompt_files: int = 0
    prompts: int = 0
    problems: list[dict[str, str]] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def summarize(dataset: Dataset, progress: Callable[[int], None] | None = None) -> DatasetSummary:
    """Read every file once, validate it, and count; bad files become problems, never exceptions."""
    out = DatasetSummary(root=str(dataset.root), layout=dataset.layout())
    out.problems = [{"file": p.file, "reason": p.reason} for p in dataset.name_problems()]
    for scene, problems in dataset.iter_checked():
        out.scenes += 1
        out.point_clouds += scene.points is not None
        out.masks += len(scene.masks)
        out.grasp_files += len(scene.grasps)
        out.grasps += sum(len(g.widths) for g in scene.grasps.values())
        if scene.prompts is not None:
            out.prompt_files += 1
            out.prompts += len(scene.prompts)
        out.complete_scenes += scene.complete and not problems
        out.problems.extend({"file": p.file, "reason": p.reason} for p in problems)
        if progress:
            progress(1)
    return out
