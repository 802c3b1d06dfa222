"""How well a review order finds planted label errors, and what an export would let through.

Measured against the truth of ``synth --label-noise`` (:mod:`annotate.synth.label_noise`) on the
store's own queue (its SQL, as every front end reads it): where the planted errors sit in the doubt
order and in the index order, per kind, and a simulated reviewer who decides the first share of the
queue correctly, then accepts the rest of an object only where the estimated errors left there are
below :data:`annotate.review.review_queue.ACCEPT_REST_BELOW`. The reviewer decides in an in-memory
copy of the store (:meth:`~annotate.review.review_store.ReviewStore.scratch_copy`), never in the real one.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from annotate.synth.label_noise import KINDS, PlantedError
from annotate.review.review_queue import store_errors_left
from annotate.review.review_store import ACCEPTED, AUTO_OK, AUTO_REJECTED, REJECTED, GraspReview, ReviewStore

Key = tuple[str, int, int]
SIMULATED_REVIEWER = "simulated reviewer"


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


def measure_orders(store: ReviewStore, planted: list[PlantedError],
                   shares: tuple[float, ...] = (0.10, 0.25), kinds: tuple[str, ...] = KINDS,
                   orders: tuple[str, ...] = ("doubt", "index")) -> dict[str, KindCounts]:
    """Per kind (and ``"all"``): planted, rejected by the filters, left waiting, found early in each of ``orders``
    (:meth:`ReviewStore.waiting`'s ``by``)."""
    truth = {(e.scene, e.object, e.row): e.kind for e in planted}
    status = {(g.scene, g.obj, g.idx): g for g in store.grasps()}
    counts = {k: KindCounts() for k in (*kinds, "all")}
    for key, kind in truth.items():
        g = status.get(key)
        for c in (counts[kind], counts["all"]):
            c.planted += 1
            if g is not None and g.status == AUTO_REJECTED:
                c.filter_rejected += 1
            elif g is not None and g.status == AUTO_OK:
                c.waiting += 1
    queues = {name: store.waiting(by=name) for name in orders}
    for name, queue in queues.items():
        for share in shares:
            found = found_in_prefix(queue, truth, share)
            for kind, n in found.items():
                counts[kind].found[f"{name}@{share:.2f}"] += n
                counts["all"].found[f"{name}@{share:.2f}"] += n
    return counts


def scene_switches(queue: list[GraspReview], share: float) -> int:
    """How often the first ``share`` of ``queue`` moves to another scene (each move loads a cloud in the viewer)."""
    head = queue[:math.ceil(share * len(queue))]
    return sum(a.scene != b.scene for a, b in zip(head, head[1:]))


@dataclass
class ExportSimulation:
    decided: int
    accepted_rest: int  # grasps accepted by "accept the rest of this object"
    left_waiting: int  # grasps of objects whose estimated errors stayed above the bar
    objects_accepted: int
    objects_left: int
    planted_exported: int


def simulate_review(store: ReviewStore, planted: list[PlantedError], share: float = 0.25) -> ExportSimulation:
    """A reviewer decides the first ``share`` of the doubt queue correctly, then accepts the rest where it is safe."""
    wrong = {(e.scene, e.object, e.row) for e in planted}
    scratch = store.scratch_copy()
    queue = scratch.waiting()
    head = queue[: math.ceil(share * len(queue))]
    by_object: dict[tuple[str, int], dict[str, list[int]]] = {}
    for g in head:
        verdict = REJECTED if (g.scene, g.obj, g.idx) in wrong else ACCEPTED
        by_object.setdefault((g.scene, g.obj), {}).setdefault(verdict, []).append(g.idx)
    for (scene, obj), verdicts in by_object.items():
        for verdict, indices in verdicts.items():
            scratch.decide(scene, obj, indices, verdict, SIMULATED_REVIEWER)
    sim = ExportSimulation(len(head), 0, 0, 0, 0, 0)
    for scene, obj in dict.fromkeys((g.scene, g.obj) for g in queue):
        left = store_errors_left(scratch, scene, obj)
        if not left.waiting:
            continue
        if left.accept_rest_ok:
            sim.accepted_rest += left.waiting
            sim.objects_accepted += 1
            sim.planted_exported += sum((g.scene, g.obj, g.idx) in wrong for g in scratch.waiting(scene, obj))
        else:
            sim.left_waiting += left.waiting
            sim.objects_left += 1
    scratch.close()
    return sim
