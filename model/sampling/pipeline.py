"""The one detection pipeline the viewer, the REST API and every command call.

A :class:`~model.sampling.plan.DetectRequest` holds every setting of a detection; :meth:`Pipeline.plan`
resolves it once into a :class:`~model.sampling.plan.DetectionPlan` (:mod:`model.sampling.plan`), and
:meth:`Pipeline.run` turns that into grasps a robot can use, in five stages after grounding:

0. **ground** the prompt when the checkpoint carries a matcher (:mod:`model.grounding`): which of the
   cloud's object proposals it names, or none. A found object (or one the user pointed at, ``target``)
   restricts a segmenting model's anchor to its points, and its passing grasps are delivered first;
   when none matches, the best guess does the same (``SAMPLE_ON_BEST_GUESS``) and
   ``Delivery.grounding.found`` says nothing matched. A pointed object is sampled with the neutral prompt
   :data:`~model.defaults.TARGET_PROMPT`: the prompt's words would pull the grasps towards what they name
   (0.40 of the grasps on a pointed object that the prompt does not name, 0.98 with the neutral prompt,
   demo scene, seed 3); the matcher's object gets half its candidates from the neutral prompt and half
   from the words, in one draw (``GROUNDED_NEUTRAL_SHARE``; docs/grounding.md);
1. **sample** ``oversample * n`` raw grasps in one batch (the scene's encoding is kept per scene
   and seed, so a further prompt on a scene already shown skips the encoder);
2. **check** each exactly: does the gripper marker hold a scene point (the CFR rule), how many
   points lie between the fingers (the closing volume);
3. **repair**, when fewer than ``n`` candidates pass, colliding grasps where a small move frees them (:data:`REPAIR_MOVES`: back off along
   the approach axis, open wider up to the gripper's limit, turn a little about the approach
   axis), re-checked after the move;
4. **score** without ground truth: the checkpoint's learned grasp evaluator when it carries one
   (:mod:`model.network.evaluator`; it scores the grasps that pass), else the twin-aware support (how
   many candidates agree);
5. **deliver** ``n`` grasps, those that pass the checks first, best score first; when fewer than
   ``n`` pass, the tail holds the best failing ones, flagged, so every figure is over ``n``.

Only the cloud, the prompt and the model are used: ground-truth masks and grasps are for scoring
(``model.evaluation.evaluate``), never for choosing. ``raw=True`` returns the plain samples as drawn, with
their checks, for research comparisons (the paper's protocol).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from typing import Any

import numpy as np

from model import defaults
from model.defaults import TARGET_PROMPT
from model.errors import InputError
from model.grounding.ground import Grounder, Grounding
from model.sampling.detector import Detection, Detector, EncodedScene, ProgressCallback, _check_points
from model.sampling.guidance import GuidanceForm
from model.sampling.plan import DetectionPlan, DetectRequest, progress_interval
from model.sampling.candidates import Candidates, neutral_rows, sample_rounds
from model.sampling.target import centroid_target
from model.threads import use_threads
from model.geometry.cloud_prep import cloud_digest
from model.geometry.grasp import MAX_WIDTH, poses_to_vectors, twin_distance_matrix
from model.geometry.gripper import grasp_checks

MIN_HELD_POINTS = 1  # a grasp must hold at least this many scene points between its fingers
SUPPORT_RADIUS = 0.4  # the CR threshold, in the 7-D grasp space (twin-aware)
SCENE_CACHE_SIZE = 8
REPAIR_SPARE = 8  # colliders repaired beyond twice the shortfall (some repairs fail)

@dataclass(frozen=True)
class Move:
    """A repair: back off ``back`` m along the approach axis, open ``wider`` m more, turn ``turn`` rad about the approach axis."""

    name: str
    back: float = 0.0
    wider: float = 0.0
    turn: float = 0.0


# Tried in this order; the first that frees a grasp and keeps points between its fingers wins.
# Chosen on the validation folder (seed 3, scenes 700-739; 1,287 colliding raw samples of the
# shipped checkpoint): the greedy cover of 99 back-off / open / turn combinations. One move alone
# frees at most 61 % of the colliders; these eight together free 98 % (MODEL_CARD.md).
REPAIR_MOVES: tuple[Move, ...] = (
    Move("back 1 cm, open 6 cm", back=0.01, wider=0.06),
    Move("back 3 cm, open 6 cm, turn +30°", back=0.03, wider=0.06, turn=np.radians(30)),
    Move("back 1 cm, open 6 cm, turn -30°", back=0.01, wider=0.06, turn=np.radians(-30)),
    Move("back 5 cm, open 6 cm, turn +15°", back=0.05, wider=0.06, turn=np.radians(15)),
    Move("open 2 cm, turn -15°", wider=0.02, turn=np.radians(-15)),
    Move("open 4 cm, turn +30°", wider=0.04, turn=np.radians(30)),
    Move("back 2 cm, turn -30°", back=0.02, turn=np.radians(-30)),
    Move("back 5 cm, open 2 cm, turn +30°", back=0.05, wider=0.02, turn=np.radians(30)),
)


@dataclass
class Verdicts:
    """Per returned grasp ``(n,)``: the exact checks, the repair applied, the score and why it passed or not."""

    collides: np.ndarray  # bool: the marker holds a scene point (CFR rule)
    held: np.ndarray  # int: scene points in the closing volume
    passed: np.ndarray  # bool: collision-free and holds at least MIN_HELD_POINTS points
    score: np.ndarray  # float: the ranking score (evaluator probability or support)
    support: np.ndarray  # int: candidates within SUPPORT_RADIUS (twin-aware)
    repair: list[str]  # the move that freed the grasp, "" for none
    evaluator: np.ndarray | None = None  # float: the evaluator's P(success) where it ran (passing grasps), else NaN

    def reason(self, i: int) -> str:
        """One line for grasp ``i``: ``ok``, ``ok (repaired: …)``, or what failed."""
        bad = []
        if self.collides[i]:
            bad.append("collides with the scene")
        if self.held[i] < MIN_HELD_POINTS:
            bad.append("nothing between the fingers")
        if bad:
            return "; ".join(bad)
        return f"ok (repaired: {self.repair[i]})" if self.repair[i] else "ok"

    def record(self, i: int) -> dict[str, Any]:
        """Grasp ``i``'s checks as JSON-ready fields."""
        return {
            "collision": bool(self.collides[i]),
            "held_points": int(self.held[i]),
            "passed": bool(self.passed[i]),
            "score": float(self.score[i]),
            "support": int(self.support[i]),
            "repair": self.repair[i] or None,
            "evaluator": None if self.evaluator is None or np.isnan(self.evaluator[i]) else float(self.evaluator[i]),
            "reason": self.reason(i),
        }


@dataclass
class Delivery:
    """What :meth:`Pipeline.run` returns: ``n`` grasps best first, their verdicts, and the raw samples they came from."""

    request: DetectRequest
    npg: bool
    poses: np.ndarray  # (n, 4, 4) camera frame
    widths: np.ndarray  # (n,) m
    vectors: np.ndarray  # (n, 7) ours
    verdicts: Verdicts
    raw: Detection  # every sample as drawn (oversample * n, or n with raw=True)
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage and "total"
    evaluator: str | None = None  # which evaluator ranked (None: support)
    form: GuidanceForm | None = None  # the guidance form and scales used (None without NPG)
    segmenter: Callable[[], np.ndarray] | None = field(default=None, repr=False)  # a segmenting checkpoint's head
    steps: int = 0  # denoising steps the sampler ran
    grounding: Grounding | None = None  # the object grasped: the matcher's choice or the user's target (None: neither)
    stage: str = ""  # "" the final delivery; else which candidates an early one holds ("first 64 of 256 candidates")
    threads: int = 0  # torch threads its stages ran on (model.threads: the cores other processes left free)

    @cached_property
    def segment(self) -> np.ndarray | None:
        """``(N,)`` probability that each point is the named object (None without a segmenting checkpoint).

        Computed on first use: the viewer and the evaluation read it, the API and the commands do not.
        """
        return None if self.segmenter is None else self.segmenter()

    @property
    def raw_sample(self) -> Detection:
        """The first ``n`` raw samples: i.i.d. draws, what a plain ``n``-grasp sampler returns (the paper's protocol)."""
        n = self.request.n
        r = self.raw
        return Detection(r.poses[:n], r.widths[:n], r.vectors[:n], r.encode_s, r.sample_s, r.total_s, r.negative)

    @property
    def passed(self) -> int:
        return int(self.verdicts.passed.sum())

    def grasps(self) -> list[dict[str, Any]]:
        """The delivered grasps best first, JSON-ready (rank, pose, width, vector and checks)."""
        return [
            {"rank": i + 1, "pose": self.poses[i].tolist(), "width": float(self.widths[i]), "vector": self.vectors[i].tolist(),
             **self.verdicts.record(i)}
            for i in range(len(self.widths))
        ]


class SceneCache:
    """The last few scene encodings, keyed by (points digest, seed); thread-safe."""

    def __init__(self, size: int = SCENE_CACHE_SIZE) -> None:
        self.size = size
        self._items: OrderedDict[tuple[str, int], EncodedScene] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, detector: Detector, points: np.ndarray, seed: int, digest: str | None = None) -> EncodedScene:
        """The encoding of ``points`` for ``seed``: kept, or made now and kept (``digest``: the points' cloud_digest,
        when the caller has it)."""
        pts = _check_points(points)
        key = (digest or cloud_digest(pts), int(seed))
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit
        encoded = detector.encode_scene(pts, seed)
        with self._lock:
            self._items[key] = encoded
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return encoded

    def __len__(self) -> int:
        return len(self._items)


# -- pure stages ------------------------------------------------------------------------------------
def check(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stage 2: ``(M,)`` collides (CFR rule), ``(M,)`` points held in the closing volume."""
    return grasp_checks(points, poses, widths)


def apply_move(poses: np.ndarray, widths: np.ndarray, move: Move) -> tuple[np.ndarray, np.ndarray]:
    """The grasps after ``move``: palm backed off along -z, yaw about the approach axis, width opened (capped)."""
    out = np.array(poses, dtype=np.float64, copy=True)
    if move.turn:
        c, s = np.cos(move.turn), np.sin(move.turn)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        out[:, :3, :3] = out[:, :3, :3] @ rz
    if move.back:
        out[:, :3, 3] -= move.back * out[:, :3, 2]
    return out, np.minimum(np.asarray(widths, dtype=np.float64) + move.wider, MAX_WIDTH)


def repair(
    points: np.ndarray, poses: np.ndarray, widths: np.ndarray, moves: Sequence[Move] = REPAIR_MOVES
) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray, np.ndarray]:
    """Stage 3: try ``moves`` in order on every grasp (all moves in one batch of checks); keep the first that frees it.

    Returns the poses, widths, the move name per grasp ("" where none freed it, the grasp then
    unchanged), and the re-checked collides / held arrays.
    """
    m = len(widths)
    # One batch of checks: the grasps as they are (row 0), then each move.
    moved = [(np.asarray(poses, float), np.asarray(widths, float))] + [apply_move(poses, widths, mv) for mv in moves]
    all_poses = np.concatenate([p for p, _ in moved])
    all_widths = np.concatenate([w for _, w in moved])
    collides, held = check(points, all_poses, all_widths)
    ok = (~collides & (held >= MIN_HELD_POINTS)).reshape(len(moved), m)[1:]
    chosen = np.where(ok.any(0), ok.argmax(0) + 1, 0) if len(moves) else np.zeros(m, int)  # 0: unchanged
    rows = chosen * m + np.arange(m)
    names = [moves[k - 1].name if k else "" for k in chosen]
    return all_poses[rows], all_widths[rows], names, collides[rows], held[rows]


def repair_colliders(
    xyz: np.ndarray, raw: Detection, collides: np.ndarray, held: np.ndarray, budget: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Stage 3 on a detection's samples: repair up to ``budget`` of the colliders, the most supported first.

    Returns poses, widths, vectors, collides, held (re-checked where repaired) and each grasp's move
    name ("" where none was applied); the inputs are not changed.
    """
    poses, widths, vectors = raw.poses.copy(), raw.widths.copy(), raw.vectors
    collides, held, names = collides.copy(), held.copy(), [""] * len(widths)
    if budget > 0 and collides.any():
        colliders = np.nonzero(collides)[0]
        idx = colliders[np.argsort(-support(vectors[colliders]), kind="stable")[:budget]]
        poses[idx], widths[idx], moved, collides[idx], held[idx] = repair(xyz, poses[idx], widths[idx])
        for j, i in enumerate(idx):
            names[i] = moved[j]
        vectors = poses_to_vectors(poses, widths)
    return poses, widths, vectors, collides, held, names


def support(vectors: np.ndarray, radius: float = SUPPORT_RADIUS) -> np.ndarray:
    """``(M,)`` int: other candidates within ``radius`` of each, by the twin-aware distance (a density estimate)."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.shape[0] == 0:
        return np.zeros(0, dtype=int)
    return (twin_distance_matrix(v, v) < radius).sum(1) - 1


def deliver_order(passed: np.ndarray, score: np.ndarray, n: int, on_target: np.ndarray | None = None) -> np.ndarray:
    """Stage 5: indices of the ``n`` grasps to return: passing ones by score, then the best failing ones.

    ``on_target``: which grasps hold points of the grounded object; among the passing ones those come first.
    """
    passed = np.asarray(passed, bool)
    first = passed if on_target is None else passed & np.asarray(on_target, bool)
    order = np.lexsort((-np.asarray(score, float), ~passed, ~first))
    return order[:n]


# -- the pipeline -----------------------------------------------------------------------------------
class Pipeline:
    """A detector (and the grasp evaluator its checkpoint carries) behind :meth:`run`; one per process is enough."""

    def __init__(self, detector: Detector, cache_size: int = SCENE_CACHE_SIZE) -> None:
        self.detector = detector
        self.scenes = SceneCache(cache_size)
        matcher = getattr(detector, "grounding", None)  # None: a detector still to be loaded, or a checkpoint without one
        self.grounder = None if matcher is None else Grounder(matcher)

    @property
    def evaluator_name(self) -> str | None:
        ev = self.detector.evaluator
        return None if ev is None else ev.name

    def plan(self, request: DetectRequest) -> DetectionPlan:
        """``request`` checked and resolved for this checkpoint (one-line InputError), e.g. before it is queued."""
        return request.plan(self.detector.traits)

    def run(
        self,
        points: np.ndarray,
        job: DetectRequest | DetectionPlan,
        *,
        callback: ProgressCallback | None = None,
        every: int = 1,
        cancel: threading.Event | None = None,
        target: Grounding | None = None,
        on_first: Callable[[Delivery], None] | None = None,
    ) -> Delivery:
        """Detect, check, repair, score and deliver ``request.n`` grasps for ``points`` ``(N, 6)``.

        ``job``: a request, or the plan :meth:`plan` made of one (a front end that checked the
        request before queueing it passes that, so nothing is resolved twice). ``target``: the
        object the user pointed at (:meth:`Grounding.pointed`); without it, and with ``request.ground``,
        the checkpoint's matcher grounds the prompt (:meth:`ground`). ``on_first``: called with a delivery
        of the first round's candidates (:func:`sample_rounds`) while the rest are drawn, so a viewer can
        show checked grippers early; the final delivery holds the same candidates with or without it.
        """
        start = time.perf_counter()
        plan = self.plan(job) if isinstance(job, DetectRequest) else job
        request = plan.request
        if request is None:
            raise TypeError("Pipeline.run takes a DetectRequest or the plan Pipeline.plan made of one")
        every = progress_interval(every)
        pts = _check_points(points)
        threads = use_threads()
        digest = cloud_digest(pts)  # one digest keys the encoding and the grounding proposals
        scene = self.scenes.get(self.detector, pts, plan.seed, digest)
        t_enc = time.perf_counter()
        grounding = target if target is not None else (self.ground(pts, plan.prompt, digest) if request.ground else None)
        if target is not None:  # the prompt's words would pull the grasps to what they name: the model is told only "the object"
            plan = replace(plan, prompt=TARGET_PROMPT)
        if grounding is not None and grounding.mask is not None and len(grounding.mask) != len(pts):
            raise InputError(f"the target mask has {len(grounding.mask)} entries, the cloud {len(pts)} points")
        chosen = None if grounding is None or not (grounding.found or defaults.SAMPLE_ON_BEST_GUESS) else grounding.mask
        centroids = None if chosen is None or not self.detector.net.segment else centroid_target(pts, chosen, scene)
        t_ground = time.perf_counter()
        xyz = pts[:, :3].astype(np.float64)
        text = self.detector.encode_text([plan.prompt])[0]
        drawn = Candidates(plan, request, pts, xyz, scene, chosen, grounding)
        before = {"encode": t_enc - start, "ground": t_ground - t_enc}
        first_s = None
        rounds = sample_rounds(plan) if on_first is not None else [(0, plan.samples)]
        grounded = centroids is not None and target is None and plan.prompt != TARGET_PROMPT  # the matcher's object
        split = neutral_rows(plan, defaults.GROUNDED_NEUTRAL_SHARE) if grounded else None
        second = None if split is None else (split, TARGET_PROMPT)  # the later rows: the anchor alone
        for i, rows in enumerate(rounds):
            t0 = time.perf_counter()
            part = self.detector.run(plan, scene, callback=callback if i == 0 else None, every=every, cancel=cancel,
                                     target=centroids, rows=rows if len(rounds) > 1 else None, second=second)
            drawn.add(part, time.perf_counter() - t0)
            if on_first is not None and i == 0 and len(rounds) > 1:
                on_first(self._deliver(drawn, text, start, before, stage=f"first {len(drawn.widths)} of {plan.samples} candidates"))
                first_s = time.perf_counter() - start
        delivery = self._deliver(drawn, text, start, before)
        delivery.threads = threads
        if first_s is not None:
            delivery.timings["first"] = first_s
        return delivery

    def _deliver(self, drawn: Candidates, text: Any, start: float, before: dict[str, float], stage: str = "") -> Delivery:
        """Repair, score and order the candidates drawn so far into a delivery (``stage``: "" for the final one);
        ``before``: the seconds the scene's encoding and the grounding took."""
        plan, request, xyz, pts, scene = drawn.plan, drawn.request, drawn.xyz, drawn.pts, drawn.scene
        raw = drawn.detection()
        collides, held = drawn.collides, drawn.held
        t_check = time.perf_counter()
        need = request.n - int((~collides & (held >= MIN_HELD_POINTS)).sum())
        budget = 2 * need + REPAIR_SPARE if request.repair and not request.raw and need > 0 else 0  # what delivery can use
        poses, widths, vectors, collides, held, names = repair_colliders(xyz, raw, collides, held, budget)
        t_repair = time.perf_counter()
        passed = ~collides & (held >= MIN_HELD_POINTS)
        sup = support(vectors)
        probs = None
        evaluator = self.detector.evaluator
        score = sup / max(len(sup) - 1, 1)
        if evaluator is not None and not request.raw:
            # Only grasps that pass are ranked by the evaluator (they come first); the flagged tail keeps support.
            # A candidate scored in an earlier round and not repaired since keeps its probability (it is per grasp).
            probs = drawn.probs(len(widths))
            todo = np.nonzero(passed & (np.isnan(probs) | np.array([bool(m) for m in names])))[0]
            if len(todo):
                probs[todo] = evaluator.predict(scene.context, text, xyz, pts[:, 3:6], poses[todo], widths[todo])
            drawn.keep_probs(probs, names)
            probs = np.where(passed, probs, np.nan)
            score = np.where(passed, probs, score)
        chosen = drawn.chosen
        on_target = None if chosen is None or request.raw else grasp_checks(xyz[chosen], poses, widths)[1] >= MIN_HELD_POINTS
        order = np.arange(len(widths)) if request.raw else deliver_order(passed, score, request.n, on_target)
        t_score = time.perf_counter()
        verdicts = Verdicts(collides[order], held[order], passed[order], np.asarray(score, float)[order], sup[order],
                            [names[i] for i in order], None if probs is None else probs[order])
        timings = {"encode": before["encode"] + raw.encode_s, "ground": before["ground"], "sample": drawn.sample_s, "check": drawn.check_s,
                   "repair": t_repair - t_check, "score": t_score - t_repair, "total": t_score - start}
        segmenter = (partial(self.detector.segment, pts, plan.prompt, seed=plan.seed, scene=scene)
                     if self.detector.net.segment and not stage else None)
        return Delivery(request, plan.npg, poses[order], widths[order], vectors[order], verdicts, raw, timings,
                        None if request.raw or evaluator is None else evaluator.name, plan.guided_form, segmenter, plan.steps,
                        drawn.grounding, stage)

    def prepare(self, points: np.ndarray, seed: int | None = None) -> None:
        """Do ahead what depends only on the cloud (its grounding proposals and, for ``seed``, its encoding), so the
        first prompt on it pays only the prompt's own work."""
        pts = _check_points(points)
        digest = cloud_digest(pts)
        if self.grounder is not None:
            self.grounder.proposals(pts, digest)
        if seed is not None:
            use_threads()
            self.scenes.get(self.detector, pts, seed, digest)

    def ground(self, points: np.ndarray, prompt: str, digest: str | None = None) -> Grounding | None:
        """The object ``prompt`` names among ``points``' proposals, by the checkpoint's matcher (None: it carries none)."""
        if self.grounder is None:
            return None
        text = self.detector.encode_text([prompt])[0].float().cpu().numpy()
        return self.grounder.ground(points, prompt, text, digest)



def warm_up(detector: Detector) -> float:
    """Run one small detection on a made-up tabletop so a server's first real request is not its slowest; seconds taken.

    The first detection in a process pays for lazy work (text-encoder weights, torch's first kernels,
    the checks' first calls); a front end calls this before it prints its address. Its scene
    encoding is dropped with the throwaway pipeline, so no cache holds it.
    """
    start = time.perf_counter()
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.3, 0.3, 7000), rng.uniform(-0.2, 0.2, 7000), np.full(7000, 0.75)])
    box = rng.uniform([-0.04, -0.04, 0.65], [0.04, 0.04, 0.75], (1192, 3))
    xyz = np.concatenate([table, box])
    rgb = np.concatenate([np.full((7000, 3), 0.6), np.tile([0.1, 0.2, 0.8], (1192, 1))])
    Pipeline(detector, cache_size=1).run(np.column_stack([xyz, rgb]), DetectRequest("grasp the blue box", n=8, steps=2))
    return time.perf_counter() - start
