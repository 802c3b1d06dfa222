"""Shared test fixtures: the real Grasp-Anything-6D samples in ../shared (skipped when absent)."""

from __future__ import annotations

import base64
import ctypes
import gc
import io
import itertools
import json
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO.parent / "shared" / "fixtures" / "grasp-anything-6d"


@pytest.fixture(scope="session")
def samples_root() -> Path:
    """The real public samples (190 partial scenes); tests that need them skip without ../shared."""
    if not SAMPLES.is_dir():
        pytest.skip(f"real Grasp-Anything-6D samples not found at {SAMPLES} (they live in ../shared, outside the repo)")
    return SAMPLES


@pytest.fixture(scope="session")
def sample_grasps(samples_root):
    """All real grasp sets as (name, poses, widths), loaded with the project's safe reader."""
    from model.io.ga6d_io import Dataset

    ds = Dataset(samples_root)
    out = []
    for sid in ds.scene_ids():
        for i in sorted(ds.files(sid).grasps):
            g = ds.load_grasps(sid, i)
            out.append((f"{sid}_{i}", g.poses, g.widths))
    return out


@pytest.fixture(scope="session")
def sample_points(samples_root):
    """All real point clouds as a list of (P, 6) arrays."""
    from model.io.ga6d_io import Dataset

    ds = Dataset(samples_root)
    return [ds.load_points(s) for s in ds.scene_ids() if ds.files(s).pc]


def _malloc_trim():
    """glibc's ``malloc_trim``, which hands freed heap pages back to the system; None where there is no glibc."""
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


_TRIM = _malloc_trim()


@pytest.fixture(scope="module", autouse=True)
def release_memory_after_each_module():
    """After a module's tests, collect its garbage and give the freed heap back. Without it glibc keeps each module's
    peak (models, scenes, training batches) and the suite's one process grew to 4 GB; with it the resident size falls
    back to a few hundred MB between modules (measured on tests/model: 1.7 GB -> 0.7 GB after test_detector)."""
    yield
    gc.collect()
    if _TRIM is not None:
        _TRIM(0)


@pytest.fixture(autouse=True, scope="session")
def text_cache(tmp_path_factory):
    """Prompt embeddings go to a per-session temp cache, never to the user's ~/.cache (session-wide, so the module
    and session fixtures that run the model, and the worker processes they start, use it too)."""
    from model.network.text_encoder import CACHE_ENV

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(CACHE_ENV, str(tmp_path_factory.getbasetemp() / "text-cache"))
        yield


@pytest.fixture(scope="session")
def ckpt(tmp_path_factory) -> Path:
    """A tiny random-weight MiniLM checkpoint in the current format, for exercising the tools."""
    import torch

    from model.io.checkpoint import save_checkpoint
    from model.network.network import LGrasp6DNet

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    config = {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}
    return save_checkpoint(path, LGrasp6DNet(384).state_dict(), config, "minilm")


# Shared synthetic output: one small run with the 2D layout, made once per session through the CLI.
N_SCENES = 3
SEED = 7


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory):
    """3 scenes (seed 7) with the 2D layout, written by ``lgrasp6d synth --workers 1``."""
    from app.cli import main as _cli_main

    out = tmp_path_factory.mktemp("synth") / "w1"
    rc = _cli_main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "1", "--grasp-anything-2d", "--quiet"])
    assert rc == 0
    return out


NOISY_SCENES, NOISY_SEED, NOISE = 2, 9, 0.2


@pytest.fixture(scope="session")
def noisy_root(tmp_path_factory):
    """2 scenes (seed 9) of the 2D layout with 20% planted label errors, by ``lgrasp6d synth --label-noise 0.2``."""
    from app.cli import main as _cli_main

    out = tmp_path_factory.mktemp("noisy") / "2d"
    rc = _cli_main(["synth", "--out", str(out), "--scenes", str(NOISY_SCENES), "--seed", str(NOISY_SEED),
                    "--grasp-anything-2d", "--label-noise", str(NOISE), "--quiet"])
    assert rc == 0
    return out


@pytest.fixture(scope="session")
def noisy_lifted(noisy_root, tmp_path_factory):
    """``noisy_root`` lifted into a review store with doubts (the cloud's parts; no model, to stay fast)."""
    from annotate.lift_job import lift_dataset

    out = tmp_path_factory.mktemp("noisy") / "lifted"
    lift_dataset(noisy_root, out, progress=False)
    return out


# ----------------------------------------------------------------------------- headless chromium
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def free_port() -> int:
    """A loopback port nobody listens on (for a server the test starts, or to show a client that none is there)."""
    return _free_port()


class DevTools:
    """The few CDP calls the test needs, on one page target."""

    def __init__(self, port: int, timeout: float = 30.0) -> None:
        from websockets.sync.client import connect

        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                    pages = [t for t in json.load(r) if t["type"] == "page"]
                if pages:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise TimeoutError("chromium's DevTools endpoint did not come up")
            time.sleep(0.2)
        self.ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=2**26, open_timeout=10)
        self.ids = itertools.count(1)

    def call(self, method: str, **params):
        msg_id = next(self.ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self.ws.recv(timeout=60))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def screenshot(self) -> "np.ndarray":  # noqa: F821 - numpy is imported lazily
        import numpy as np
        from PIL import Image

        data = self.call("Page.captureScreenshot", format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))

    def close(self) -> None:
        self.ws.close()

    @staticmethod
    def wait_until(predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}")
            time.sleep(0.2)

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page."""
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True).get("result", {}).get("value")

    def focus_text_box_before(self, button: str) -> bool:
        """Focus the last text box above the button labelled ``button`` (a panel's text field); False until both exist."""
        return self.evaluate(FOCUS_TEXT_BOX_BEFORE % json.dumps(button)) is True


FOCUS_TEXT_BOX_BEFORE = """(() => {
  const button = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === %s);
  if (!button) return false;
  const boxes = [...document.querySelectorAll('input')].filter(
      i => i.type === 'text' && button.compareDocumentPosition(i) & Node.DOCUMENT_POSITION_PRECEDING);
  const box = boxes[boxes.length - 1];
  if (!box) return false;
  box.focus();
  return box === document.activeElement;
})()"""


@pytest.fixture
def chromium(tmp_path):
    """A factory: start Debian's headless chromium (no downloads) and return a DevTools page; closed after the test."""
    if CHROMIUM is None:
        pytest.skip("Debian's chromium is not installed (the README's test set-up installs it)")
    started = []

    def launch() -> DevTools:
        port = _free_port()
        proc = subprocess.Popen(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--use-gl=angle",
             "--use-angle=swiftshader", "--no-first-run", "--disable-extensions", f"--user-data-dir={tmp_path / 'profile'}",
             f"--remote-debugging-port={port}", "--window-size=1280,800", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        devtools = DevTools(port)
        started.append((proc, devtools))
        return devtools

    yield launch
    for proc, devtools in started:
        devtools.close()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
