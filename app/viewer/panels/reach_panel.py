"""The viewer's Reachability panel: where the arm stands, which grippers it can reach, the arm at a grasp.

The robot base is a node under the camera-frame world (``/world/robot``) placed at
``inv(T_base_camera)``; a gizmo on it moves the base, numeric fields set it, and it is saved to /
loaded from the ``{"T_base_camera": 4x4}`` JSON. With *Reachability* on, every final gripper is
checked with pink (:mod:`app.ik.reachability`) in a worker thread and recoloured (cyan reachable,
dark grey not); clicking a gripper shows the arm in its solved configuration, animated from the
pre-grasp to the grasp, with joint values and margins to the limits.

The arm is drawn with ``viser.extras.ViserUrdf`` from the URDF's own geometry; when mesh files are
missing (:attr:`app.ik.robot.Robot.notice`) or ViserUrdf fails on the file, it is drawn from
simple shapes instead (:class:`ShapeArm`: cylinders between joint origins, spheres at the joints)
and the panel says why.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose, save_base_pose
from app.ik.reachability import Reach, reachability
from app.ik.robot import Robot
from app.viewer.result import Result
from app.viewer.session import ViewerSession
from model.errors import LGrasp6DError, first_line

REACHABLE = (0, 200, 255)
UNREACHABLE = (70, 70, 70)
BASE_NODE = "/world/robot"
ANIMATION_S = 1.0
ANIMATION_FRAMES = 20
SHAPE_COLOUR = (255, 115, 13)  # the iiwa's orange
JOINT_COLOUR = (140, 140, 140)


def _wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (float(w), float(x), float(y), float(z))


def _z_to(direction: np.ndarray) -> tuple[float, float, float, float]:
    """The rotation (wxyz) taking +z to ``direction`` (identity for a zero vector)."""
    d = np.asarray(direction, float)
    n = np.linalg.norm(d)
    if n < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    d = d / n
    if d[2] < -1 + 1e-9:
        return (0.0, 1.0, 0.0, 0.0)  # half a turn about x
    w = np.array([1.0 + d[2], -d[1], d[0], 0.0])  # (1 + z.d, z x d), normalised below
    return tuple(map(float, w / np.linalg.norm(w)))


class ArmDrawing(Protocol):
    """What the panel needs of a drawn arm: viser's ViserUrdf and :class:`ShapeArm` both have it."""

    def update_cfg(self, q: np.ndarray) -> None: ...

    def remove(self) -> None: ...


class ShapeArm:
    """The arm from simple shapes under ``root``: a cylinder per bone of :meth:`Robot.bones`, a sphere per joint.

    Used when the URDF's meshes cannot be shown; it has ViserUrdf's ``update_cfg``/``remove`` so
    the panel animates either the same way.
    """

    def __init__(self, scene, root: str, robot: Robot, q: np.ndarray) -> None:
        self.robot = robot
        self.root = scene.add_frame(root, show_axes=False)
        bones = robot.bones(q)
        length = float(np.linalg.norm(bones[:, 1] - bones[:, 0], axis=1).sum())
        self.radius = float(np.clip(0.03 * length, 0.005, 0.06))
        self.links = [scene.add_cylinder(f"{root}/link_{i}", radius=self.radius, height=1.0, color=SHAPE_COLOUR,
                                         cast_shadow=False, receive_shadow=False) for i in range(len(bones))]
        self.joints = [scene.add_icosphere(f"{root}/joint_{i}", radius=1.25 * self.radius, color=JOINT_COLOUR,
                                           subdivisions=2, cast_shadow=False, receive_shadow=False) for i in range(len(bones))]
        self.update_cfg(q)

    def update_cfg(self, q: np.ndarray) -> None:
        """Move the shapes to configuration ``q`` (RuntimeError once removed, as viser's handles do)."""
        for bone, link, joint in zip(self.robot.bones(q), self.links, self.joints):
            a, b = bone
            link.position = tuple(map(float, (a + b) / 2))
            link.wxyz = _z_to(b - a)
            link.height = max(float(np.linalg.norm(b - a)), 1e-4)
            joint.position = tuple(map(float, b))

    def remove(self) -> None:
        self.root.remove()  # and every shape under it


class ReachPanel:
    """Reachability controls for one viewer session."""

    def __init__(self, session: ViewerSession, robot: Robot, T_base_camera: np.ndarray | None = None,
                 base_pose_file: str | None = None) -> None:
        self.session = session
        self.robot = robot
        self.T_base_camera = np.array(DEFAULT_T_BASE_CAMERA if T_base_camera is None else T_base_camera, float)
        self.answers: list[Reach] | None = None
        self._result_id: int | None = None
        self._lock = threading.Lock()
        self._arm: ArmDrawing | None = None
        self._shapes_only = bool(robot.missing_meshes)  # also set once ViserUrdf has failed on this URDF
        self._animation: threading.Thread | None = None
        gui = session.gui
        with gui.add_folder("Reachability", expand_by_default=False):
            self.enabled = gui.add_checkbox("Reachability", initial_value=False, hint=f"IK (pink) for {robot.urdf.name}")
            self.show_robot = gui.add_checkbox("Show arm", initial_value=True, hint="draw the arm while reachability is on")
            cam = self.T_base_camera
            self.cam_position = gui.add_vector3("Camera in base (m)", initial_value=tuple(cam[:3, 3]), step=0.01)
            self.cam_rpy = gui.add_vector3(
                "Camera rpy in base (°)", initial_value=tuple(Rotation.from_matrix(cam[:3, :3]).as_euler("xyz", degrees=True)), step=1.0
            )
            self.apply_button = gui.add_button("Apply base pose")
            self.file = gui.add_text("Base pose file", initial_value=base_pose_file or "base_pose.json")
            self.save_button = gui.add_button("Save")
            self.load_button = gui.add_button("Load")
            self.notice = gui.add_markdown(f"**Note:** {robot.notice}" if robot.notice else "")
            self.summary = gui.add_markdown("")
            self.joints = gui.add_markdown("")
        self.enabled.on_update(lambda _: (self._place_base(), self.refresh()))
        self.show_robot.on_update(lambda _: self._place_base())
        self.apply_button.on_click(lambda _: self.set_base_from_fields())
        self.save_button.on_click(lambda _: self.save())
        self.load_button.on_click(lambda _: self.load())
        session.subscribe("scene", lambda _: self.result_changed(None))
        session.subscribe("result", self.result_changed)
        session.subscribe("pick", self.grasp_selected)
        self._place_base()

    # ---------------------------------------------------------------------------- base pose
    def _place_base(self) -> None:
        """Put the gizmo and the arm at inv(T_base_camera) in the camera-frame world.

        The arm is drawn only while reachability is on: standing between the default camera and
        the table, it would hide the scene a user first looks at. It is drawn from simple shapes
        when the URDF's meshes are missing or ViserUrdf cannot load it.
        """
        scene = self.session.scene_api
        T_cam_base = np.linalg.inv(self.T_base_camera)
        visible = bool(self.show_robot.value and self.enabled.value)
        if self._arm is not None:  # re-adding the gizmo below replaces the node the arm hangs from
            self._arm.remove()
            self._arm = None
        self.gizmo = scene.add_transform_controls(
            BASE_NODE, scale=0.25, position=tuple(T_cam_base[:3, 3]), wxyz=_wxyz(T_cam_base[:3, :3]), visible=visible
        )
        self.gizmo.on_update(lambda _: self._from_gizmo())
        if not visible:
            return
        if not self._shapes_only:
            try:
                from viser.extras import ViserUrdf

                urdf = ViserUrdf(self.session.target, self.robot.urdf, root_node_name=f"{BASE_NODE}/arm")
                urdf.update_cfg(self.robot.home)
                self._arm = urdf
                return
            except Exception as exc:  # a user URDF viser cannot load must not stop the viewer: draw shapes instead
                self._remove_partial_urdf()
                self._shapes_only = True
                self.notice.content = (f"**Arm drawn from simple shapes:** the URDF viewer could not load "
                                       f"{self.robot.urdf.name} ({type(exc).__name__}: {first_line(exc)})")
        self._arm = ShapeArm(scene, f"{BASE_NODE}/arm", self.robot, self.robot.home)

    def _remove_partial_urdf(self) -> None:
        """Drop whatever a failed ViserUrdf added under the arm's node (removing a node removes its subtree)."""
        self.session.scene_api.add_frame(f"{BASE_NODE}/arm", show_axes=False).remove()

    def _from_gizmo(self) -> None:
        T_cam_base = np.eye(4)
        T_cam_base[:3, :3] = Rotation.from_quat(np.roll(np.asarray(self.gizmo.wxyz, float), -1)).as_matrix()
        T_cam_base[:3, 3] = self.gizmo.position
        self._set_base(np.linalg.inv(T_cam_base), move_gizmo=False)

    def set_base_from_fields(self) -> None:
        """Move the base to the pose typed in the numeric fields."""
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", self.cam_rpy.value, degrees=True).as_matrix()
        T[:3, 3] = self.cam_position.value
        self._set_base(T)

    def _set_base(self, T_base_camera: np.ndarray, move_gizmo: bool = True) -> None:
        self.T_base_camera = np.asarray(T_base_camera, float)
        self.cam_position.value = tuple(map(float, self.T_base_camera[:3, 3]))
        self.cam_rpy.value = tuple(map(float, Rotation.from_matrix(self.T_base_camera[:3, :3]).as_euler("xyz", degrees=True)))
        if move_gizmo:
            T_cam_base = np.linalg.inv(self.T_base_camera)
            self.gizmo.position, self.gizmo.wxyz = tuple(T_cam_base[:3, 3]), _wxyz(T_cam_base[:3, :3])
        self.answers = None
        self.refresh()

    def save(self) -> Path | None:
        """Write the base pose to the file named in the panel; its path, or None with the reason shown."""
        try:
            path = save_base_pose(self.file.value, self.T_base_camera)
        except (LGrasp6DError, OSError) as exc:
            self.summary.content = f"**Not saved:** {exc}"
            return None
        self.summary.content = f"Saved the base pose to `{path}`."
        return path

    def load(self) -> bool:
        """Read the base pose from the file named in the panel; False with the reason shown."""
        try:
            T = load_base_pose(self.file.value)
        except LGrasp6DError as exc:
            self.summary.content = f"**Not loaded:** {exc}"
            return False
        self._set_base(T)
        return True

    # -------------------------------------------------------------------------- reachability
    def result_changed(self, result: Result | None) -> None:
        """A new detection (or none, on a new scene) is on screen: drop old answers, check the new grasps when enabled."""
        self.answers = None
        self.refresh()

    def refresh(self) -> None:
        """Start (or clear) the reachability check of the grippers on screen."""
        result = self.session.result
        if not self.enabled.value or result is None:
            self.summary.content = "" if not self.enabled.value else "Detect grasps first."
            if result is not None and not self.enabled.value:
                self.session.colour_grasps(None)
            return
        self.summary.content = "Checking reachability…"
        thread = threading.Thread(target=self._check, args=(result,), daemon=True, name="lgrasp6d-reach")
        self._thread = thread
        thread.start()

    def wait(self, timeout: float = 60.0) -> None:
        """Block until the running reachability check ends (tests, scripts)."""
        thread = getattr(self, "_thread", None)
        if thread is not None:
            thread.join(timeout)

    def _check(self, result: Result) -> None:
        start = time.perf_counter()
        try:
            scene = self.session.scene
            answers = reachability(self.robot, self.T_base_camera, result.detection.poses,
                                   points=scene.points if scene is not None else None)
        except LGrasp6DError as exc:
            self.summary.content = f"**Reachability failed:** {exc}"
            return
        seconds = time.perf_counter() - start
        if self.session.result is not result or not self.enabled.value:
            return  # a newer detection or the toggle went off meanwhile
        with self._lock:
            self.answers = answers
        colours = np.array([REACHABLE if a.reachable else UNREACHABLE for a in answers], dtype=np.uint8)
        self.session.colour_grasps(colours)
        n = sum(a.reachable for a in answers)
        clear = sum(1 for a in answers if a.reachable and not a.scene_collision)
        self.summary.content = (
            f"**{n} of {len(answers)} reachable** ({clear} with the arm clear of the scene) · "
            f"{seconds * 1000 / max(len(answers), 1):.1f} ms per grasp"
        )

    def grasp_selected(self, index: int) -> None:
        """Show the arm at grasp ``index``: animated pre-grasp -> grasp, joint values and margins."""
        answers = self.answers
        if not self.enabled.value or answers is None or not 0 <= index < len(answers):
            return
        a = answers[index]
        deg = np.degrees(a.q)
        margin = np.degrees(np.minimum(np.array(a.q) - self.robot.lower, self.robot.upper - np.array(a.q)))
        rows = ["| joint | q (°) | margin (°) |", "|---|---|---|"] + [
            f"| {name} | {v:+.1f} | {m:.1f} |" for name, v, m in zip(self.robot.joint_names, deg, margin)
        ]
        state = "reachable" if a.reachable else "not reachable"
        self.joints.content = (
            f"**Grasp {index}: {state}** · error {a.position_error_m * 1000:.2f} mm / {a.orientation_error_deg:.2f}°"
            + ("" if a.scene_collision is None else (" · arm hits the scene" if a.scene_collision else " · arm clear"))
            + "\n\n" + "\n".join(rows)
        )
        if self._arm is not None:
            self._animation = threading.Thread(target=self._animate, args=(np.array(a.q_pregrasp), np.array(a.q)), daemon=True)
            self._animation.start()

    def _animate(self, q_from: np.ndarray, q_to: np.ndarray) -> None:
        arm = self._arm
        for k in range(ANIMATION_FRAMES + 1):
            if self._arm is not arm:
                return  # the arm was hidden or redrawn meanwhile
            try:
                arm.update_cfg(q_from + (q_to - q_from) * k / ANIMATION_FRAMES)
            except RuntimeError:  # removed between the check and the update (viser refuses writes to removed nodes)
                return
            time.sleep(ANIMATION_S / ANIMATION_FRAMES)
