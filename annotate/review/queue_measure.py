"""How well a review order finds planted label errors, and what an export would let through (pure functions).

Measured against the truth of ``synth --label-noise`` (:mod:`annotate.synth.label_noise`): where the
planted errors sit in a review order, per kind, and a simulated reviewer who decides the first
share of the queue correctly, then accepts the rest of an object only where the estimated errors
left there are below :data:`annotate.review.review_queue.ACCEPT_REST_BELOW`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from annotate.synth.label_noise import KINDS, PlantedError
from annotate.review.review_queue import errors_left, order, waiting
from annotate.review.review_store import AUTO_OK, AUTO_REJECTED, GraspReview

Key = tuple[str, int, int]


def index_order(grasps: list[GraspReview]) -> list[GraspReview]:
    """The order the Annotate panel used before doubts: scene, object, index."""
    return sorted(grasps, key=lambda g: (g.scene, g.obj, g.idx))


@dataclass
class KindCounts:
    planted: int = 0
    filter_rejected: int = 0
    waiting: int = 0
    found: dict[str, int] = field(default_factory=Counter)  # "doubt@0.10" -> planted waiting errors in that prefix


def found_in_prefix(queue: list[GraspReview], truth: dict[Key, str], share: float) -> Counter:
    """Per kind, the planted errors among the first ``ceil(share * len(queue))`` grasps of ``queue``."""
    k = math.ceil(share * len(queue))
    return Counter(truth[(g.scene, g.obj, g.idx)] for g in queue[:k] if (g.scene, g.obj, g.idx) in truth)


def measure_orders(grasps: list[GraspReview], planted: list[PlantedError],
                   shares: tuple[float, ...] = (0.10, 0.25)) -> dict[str, KindCounts]:
    """Per kind (and ``"all"``): planted, rejected by the filters, left waiting, found early by doubt and by index order."""
    truth = {(e.scene, e.object, e.row): e.kind for e in planted}
    status = {(g.scene, g.obj, g.idx): g for g in grasps}
    counts = {k: KindCounts() for k in (*KINDS, "all")}
    for key, kind in truth.items():
        g = status.get(key)
        for c in (counts[kind], counts["all"]):
            c.planted += 1
            if g is not None and g.status == AUTO_REJECTED:
                c.filter_rejected += 1
            elif g is not None and g.status == AUTO_OK:
                c.waiting += 1
    queues = {"doubt": order(waiting(grasps)), "index": index_order(waiting(grasps))}
    for name, queue in queues.items():
        for share in shares:
            found = found_in_prefix(queue, truth, share)
            for kind, n in found.items():
                counts[kind].found[f"{name}@{share:.2f}"] += n
                counts["all"].found[f"{name}@{share:.2f}"] += n
    return counts


@dataclass
class ExportSimulation:
    decided: int
    accepted_rest: int  # grasps accepted by "accept the rest of this object"
    left_waiting: int  # grasps of objects whose estimated errors stayed above the bar
    objects_accepted: int
    objects_left: int
    planted_exported: int


def simulate_review(grasps: list[GraspReview], planted: list[PlantedError], share: float = 0.25) -> ExportSimulation:
    """A reviewer decides the first ``share`` of the doubt queue correctly, then accepts the rest where it is safe."""
    wrong = {(e.scene, e.object, e.row) for e in planted}
    queue = order(waiting(grasps))
    decided = {(g.scene, g.obj, g.idx) for g in queue[: math.ceil(share * len(queue))]}
    rest: dict[tuple[str, int], list[GraspReview]] = {}
    for g in queue:
        if (g.scene, g.obj, g.idx) not in decided:
            rest.setdefault((g.scene, g.obj), []).append(g)
    sim = ExportSimulation(len(decided), 0, 0, 0, 0, 0)
    for rows in rest.values():
        left = errors_left(rows)
        if left.accept_rest_ok:
            sim.accepted_rest += len(rows)
            sim.objects_accepted += 1
            sim.planted_exported += sum((g.scene, g.obj, g.idx) in wrong for g in rows)
        else:
            sim.left_waiting += len(rows)
            sim.objects_left += 1
    return sim
