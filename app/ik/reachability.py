"""Can the arm reach a detected grasp? Differential IK with pink, joint limits enforced.

For each grasp (camera frame) the target is taken to the robot base with ``T_base_camera``; pink
solves first the **pre-grasp** (10 cm back along the approach axis) from the nominal
configuration, then the **grasp** from the pre-grasp solution, so the two solutions belong to one
straight approach. Each solve runs pink's QP (``daqp``) with :class:`pink.limits.ConfigurationLimit`
(a step never leaves the joint range) and a large step ``dt`` (offline IK: velocity limits are
for streaming to a robot, not for this check), stops at the tolerances (2 mm, 2°) or when the
error stops improving (an unreachable pose never converges), and retries from a few seeded random
configurations before calling a pose unreachable. The reported errors are measured by forward
kinematics of the returned configuration, which always lies within the joint limits.

Optional: the arm's links (capsules between consecutive joint origins) against the scene points
with python-fcl.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pink
import pinocchio as pin
from pink.limits import ConfigurationLimit

from app.ik.robot import Robot
from model.errors import InputError

PRE_GRASP_BACKOFF = 0.10  # m along -approach
POSITION_TOL = 0.002  # m
ORIENTATION_TOL_DEG = 2.0
MAX_ITER = 60
RESTARTS = 3
DT = 1.0
LINK_RADIUS = 0.06  # m: the arm's links as capsules, for the optional scene check


@dataclass
class Reach:
    """One grasp's answer: reachable, errors of the grasp solution, joint values (radians), margins."""

    reachable: bool
    position_error_m: float
    orientation_error_deg: float
    q: list[float]
    q_pregrasp: list[float]
    min_limit_margin_deg: float
    iterations: int
    scene_collision: bool | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def pose_error(robot: Robot, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Position (m) and orientation (deg) error between FK(q) and ``target``."""
    T = robot.fk(q)
    dp = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
    cos = (np.trace(T[:3, :3].T @ target[:3, :3]) - 1.0) / 2.0
    return dp, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


class Solver:
    """pink IK for one robot; reuses its tasks and limits across solves."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.data = robot.model.createData()
        self.task = pink.FrameTask(robot.tool_frame, position_cost=1.0, orientation_cost=1.0, lm_damping=1e-2)
        self.posture = pink.PostureTask(cost=1e-3)
        self.posture.set_target(robot.home)
        self.limits = [ConfigurationLimit(robot.model, config_limit_gain=0.5)]
        self._flange_target = np.linalg.inv(robot.tool_from_flange())

    def solve(self, target: np.ndarray, q0: np.ndarray, max_iter: int = MAX_ITER) -> tuple[np.ndarray, int, bool]:
        """Configuration for the grasp-frame ``target`` (base frame) from ``q0``; (q, iterations, converged)."""
        cfg = pink.Configuration(self.robot.model, self.data, np.clip(q0, self.robot.lower, self.robot.upper))
        self.task.set_target(pin.SE3(target @ self._flange_target))
        best = np.inf
        stalled = 0
        for it in range(1, max_iter + 1):
            v = pink.solve_ik(cfg, [self.task, self.posture], DT, solver="daqp", limits=self.limits)
            cfg.integrate_inplace(v, DT)
            e = self.task.compute_error(cfg)
            dp, dr = float(np.linalg.norm(e[:3])), float(np.degrees(np.linalg.norm(e[3:])))
            if dp < POSITION_TOL * 0.5 and dr < ORIENTATION_TOL_DEG * 0.5:
                return cfg.q.copy(), it, True
            score = dp + dr * 1e-3
            if score < best - 1e-6:
                best, stalled = score, 0
            else:
                stalled += 1
                if stalled >= 8:  # the error no longer improves: a limit or an unreachable pose
                    break
        return cfg.q.copy(), it, False


def _margin_deg(robot: Robot, q: np.ndarray) -> float:
    return float(np.degrees(np.min(np.minimum(q - robot.lower, robot.upper - q))))


def pre_grasp(pose: np.ndarray, backoff: float = PRE_GRASP_BACKOFF) -> np.ndarray:
    """The pose ``backoff`` metres back along its approach axis (grasp +z)."""
    out = np.array(pose, float, copy=True)
    out[:3, 3] -= backoff * out[:3, 2]
    return out


def reach_one(solver: Solver, target: np.ndarray, rng: np.random.Generator) -> Reach:
    """Pre-grasp from home (then from random restarts), then the grasp from the pre-grasp solution."""
    robot = solver.robot
    starts = [robot.home] + [rng.uniform(robot.lower * 0.8, robot.upper * 0.8) for _ in range(RESTARTS)]
    best: Reach | None = None
    total = 0
    for q0 in starts:
        q_pre, n1, ok_pre = solver.solve(pre_grasp(target), q0)
        q, n2, ok = solver.solve(target, q_pre)
        total += n1 + n2
        dp, dr = pose_error(robot, q, target)
        reachable = bool(ok and ok_pre and dp <= POSITION_TOL and dr <= ORIENTATION_TOL_DEG)
        answer = Reach(reachable, dp, dr, q.tolist(), q_pre.tolist(), _margin_deg(robot, q), total)
        if best is None or (answer.position_error_m + answer.orientation_error_deg * 1e-3) < (
            best.position_error_m + best.orientation_error_deg * 1e-3
        ):
            best = answer
        if reachable:
            return answer
    best.iterations = total
    return best


def check_poses(base_poses: np.ndarray) -> np.ndarray:
    poses = np.asarray(base_poses, float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.isfinite(poses).all():
        raise InputError(f"grasp poses must be finite (N, 4, 4) arrays, got {poses.shape}")
    return poses


def reachability(
    robot: Robot,
    T_base_camera: np.ndarray,
    camera_poses: np.ndarray,
    *,
    points: np.ndarray | None = None,
    seed: int = 0,
) -> list[Reach]:
    """Reachability of grasps given in the camera frame; with ``points`` (camera frame) also arm-vs-scene collision."""
    poses = check_poses(camera_poses)
    base = np.einsum("ij,njk->nik", np.asarray(T_base_camera, float), poses)
    solver = Solver(robot)
    rng = np.random.default_rng(seed)
    answers = [reach_one(solver, T, rng) for T in base]
    if points is not None and len(answers):
        collider = ArmCollider(robot, np.asarray(T_base_camera, float), points)
        for a in answers:
            a.scene_collision = collider.collides(np.array(a.q))
    return answers


class ArmCollider:
    """The arm's links as fcl capsules against the scene points (camera frame, moved to the base frame)."""

    def __init__(self, robot: Robot, T_base_camera: np.ndarray, points: np.ndarray) -> None:
        from model.geometry.collider import SceneCollider

        xyz = np.asarray(points, float)[:, :3]
        base_xyz = xyz @ T_base_camera[:3, :3].T + T_base_camera[:3, 3]
        self.robot = robot
        self.scene = SceneCollider(base_xyz)

    def collides(self, q: np.ndarray) -> bool:
        import fcl

        origins = self.robot.link_origins(q)
        # skip the base (the robot stands there) and the last segment (flange to tool: the gripper's own)
        for a, b in zip(origins[1:-2], origins[2:-1]):
            length = float(np.linalg.norm(b - a))
            if length < 1e-6:
                continue
            z = (b - a) / length
            x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
            x /= np.linalg.norm(x)
            R = np.stack([x, np.cross(z, x), z], 1)
            obj = fcl.CollisionObject(fcl.Capsule(LINK_RADIUS, length), fcl.Transform(R, (a + b) / 2))
            data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1))
            self.scene.manager.collide(obj, data, fcl.defaultCollisionCallback)
            if data.result.is_collision:
                return True
        return False
