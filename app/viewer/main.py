"""``lgrasp6d-viewer DATASET_DIR``: serve the viewer for a folder of scenes and print its URL.

The scene list comes from file names (a scene is read when a tab opens it), the checkpoint is
loaded once and shared, and every browser tab gets its own :class:`~app.viewer.tab.ViewerTab`.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from pathlib import Path

import numpy as np
import viser

from annotate.review.ga6d_import import review_store_for
from annotate.review.review_store import ReviewStore, open_store
from app.api.server import BackgroundServer, is_loopback, read_token
from app.api.service import ServiceState
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA, load_base_pose
from app.ik.robot import Robot, load_robot
from app.clouds.scene_sources import DatasetSource, SceneSource, open_source
from app.signals import restore_interrupt
from model.threads import apply_process_policy
from app.viewer.session import ViewerSession
from app.viewer.tab import ViewerTab
from app.viewer.worker import on_worker
from model.sampling.pipeline import Pipeline, warm_up
from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT, load_detector
from model.sampling.detector import Detector
from model.errors import LGrasp6DError

log = logging.getLogger("lgrasp6d.viewer")


class Viewer:
    """The server: one source, one detector, one tab per connected client."""

    def __init__(
        self,
        source: SceneSource,
        detector: Detector | None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        detector_error: str | None = None,
        review_store: ReviewStore | None = None,
        robot: Robot | None = None,
        T_base_camera: np.ndarray | None = None,
        labels_root: Path | None = None,
    ) -> None:
        self.source = source
        self.labels_root = labels_root
        self.robot = robot
        self.T_base_camera = T_base_camera
        self.review_store = review_store
        self.detector = detector
        self.pipeline = Pipeline(detector) if detector is not None else None  # one scene-encoding cache for every tab
        self.detector_error = detector_error
        self.compute_lock = threading.Lock()
        self.tabs: dict[int, ViewerTab] = {}
        self._tabs_lock = threading.Lock()
        self.server = viser.ViserServer(host=host, port=port, label="LGrasp6D Studio", verbose=False)
        self.server.gui.configure_theme(titlebar_content=None, dark_mode=False)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        """The port the viewer listens on (the next free one when the asked port was busy)."""
        return self.server.get_port()

    @property
    def sessions(self) -> dict[int, ViewerSession]:
        """Each connected client's session, by client id."""
        with self._tabs_lock:
            return {cid: tab.session for cid, tab in self.tabs.items()}

    def url(self) -> str:
        """The address to open in a browser."""
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{self.port}"

    def _connect(self, client: viser.ClientHandle) -> None:
        try:
            session = ViewerSession(client, self.source, self.detector, self.compute_lock,
                                    detector_error=self.detector_error, pipeline=self.pipeline)
            tab = ViewerTab(session, review_store=self.review_store, robot=self.robot, T_base_camera=self.T_base_camera,
                            labels_root=self.labels_root)
        except Exception:  # one tab's failure must not stop the server
            log.exception("building the viewer for client %s", client.client_id)
            return
        with self._tabs_lock:
            self.tabs[client.client_id] = tab

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self.tabs.pop(client.client_id, None)
        if tab is not None:
            tab.session.cancel()

    def stop(self) -> None:
        """Cancel every tab's detection and stop the server."""
        for session in self.sessions.values():
            session.cancel()
        self.server.stop()


SAME_FOLDER = ""  # --label without a folder: save into the dataset itself


def labels_root(option: str | None, source: SceneSource) -> Path | None:
    """Where Label mode saves (None: no Label mode); --label alone means the dataset folder, which must not be zipped."""
    if option is None:
        return None
    if option != SAME_FOLDER:
        return Path(option)
    if not isinstance(source, DatasetSource) or any(source.dataset.layout().get(k) == "zip" for k in ("pc_mask", "grasp_prompt")):
        raise LGrasp6DError(f"{source.root} is not a Grasp-Anything-6D folder with pc_mask/ and grasp_prompt/ folders "
                            "(zips or other clouds): give a folder for the labels, --labels DIR")
    return source.root


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="lgrasp6d-viewer",
        description="Browse scenes, type a prompt and watch the grippers land (a viser web app).",
    )
    p.add_argument("data", help="a Grasp-Anything-6D folder (or zips), a folder of .ply/.pcd/.npy clouds, or of RGB-D frames")
    p.add_argument("--checkpoint", help=f"model checkpoint (default: {DEFAULT_CHECKPOINT} when present)")
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; a busy port moves to the next free one)")
    p.add_argument("--store", help="review store for the Annotate mode (default DATASET/review.sqlite when it exists)")
    p.add_argument("--review", action="store_true",
                   help="Annotate mode on a Grasp-Anything-6D folder's own grasps: on first use their review store is made "
                        "(DATASET/review.sqlite or --store) with cloud-only doubts; `lgrasp6d review --init` adds the model's opinion")
    p.add_argument("--label", "--labels", dest="labels", nargs="?", const=SAME_FOLDER, metavar="DIR",
                   help="Label mode: select objects' points, name them, save pc_mask/ + grasp_prompt/ + labels.json in DIR "
                        "(--label alone: in DATASET itself, when it is a Grasp-Anything-6D folder)")
    p.add_argument("--robot-urdf", help="your arm's URDF for the Reachability panel (default: the shipped KUKA LBR iiwa 14)")
    p.add_argument("--tool-frame", help="the URDF frame the grasp frame is attached to (default flange)")
    p.add_argument("--tool-offset", type=float, default=0.0, help="adapter length from tool frame to grasp frame along +z, m")
    p.add_argument("--base-pose", help='JSON {"T_base_camera": 4x4}: the camera in the robot base frame')
    p.add_argument("--api-port", type=int, default=8000, help="port of the REST API started beside the viewer (default 8000)")
    p.add_argument("--no-api", action="store_true", help="do not start the REST API")
    p.add_argument("--token-file", help="bearer token for the API (required when --host is not a loopback address)")
    p.add_argument("--device", choices=("cpu", "cuda"), default=None, help="default: cuda when available, else cpu")
    return p


def main(argv: list[str] | None = None) -> int:
    restore_interrupt()  # started with `&` from a script, SIGINT arrives ignored: Ctrl+C / kill -INT must still stop it
    args = build_parser().parse_args(argv)
    apply_process_policy()  # numpy on one thread, torch on the free cores (model/threads.py)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        source = open_source(args.data)
        ids = source.scene_ids()
    except LGrasp6DError as exc:
        print(f"lgrasp6d-viewer: error: {exc}", file=sys.stderr)
        return 2
    if not 0 <= args.port <= 65535:
        print(f"lgrasp6d-viewer: error: port {args.port} is not in 0..65535", file=sys.stderr)
        return 2
    try:
        store = review_store_for(args.data, args.store) if args.review else open_store(args.data, args.store)
        robot = load_robot(args.robot_urdf, args.tool_frame, args.tool_offset)
        T_base_camera = load_base_pose(args.base_pose) if args.base_pose else None
        labels = labels_root(args.labels, source)
        detector, why = on_worker(load_detector, args.checkpoint, args.device)  # all torch work on one thread
    except LGrasp6DError as exc:
        print(f"lgrasp6d-viewer: error: {exc}", file=sys.stderr)
        return 2
    if detector is None:
        print(f"lgrasp6d-viewer: warning: no model, browsing only ({why})", file=sys.stderr)
    else:  # the first detection in a process is several times slower: pay for it before anyone connects
        print(f"model warmed up in {on_worker(warm_up, detector):.1f} s", flush=True)
    viewer = Viewer(source, detector, host=args.host, port=args.port, detector_error=why, review_store=store,
                    robot=robot, T_base_camera=T_base_camera, labels_root=labels)
    print(f"{len(ids)} scenes ({source.kind}) from {source.root}" + (f"; annotating with {store.path}" if store else "")
          + (f"; labels in {labels}" if labels else ""))
    print(f"LGrasp6D viewer: open {viewer.url()} in a browser (Ctrl+C stops it)", flush=True)
    api = None
    if not args.no_api:
        try:
            state = ServiceState(source, detector, why, store, robot, T_base_camera if T_base_camera is not None else DEFAULT_T_BASE_CAMERA,
                                 token=read_token(args.token_file, args.host), viewer_url=viewer.url())
            api = BackgroundServer(state, host=args.host, port=args.api_port).start()
            print(f"REST API: http://{'127.0.0.1' if is_loopback(args.host) else args.host}:{api.port} (docs at /docs, dashboard at /)", flush=True)
        except LGrasp6DError as exc:
            print(f"lgrasp6d-viewer: warning: REST API not started: {exc}", file=sys.stderr)
    try:
        viewer.server.sleep_forever()
    except KeyboardInterrupt:
        pass
    finally:
        if api is not None:
            api.stop()
        viewer.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
