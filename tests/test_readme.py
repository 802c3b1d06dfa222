"""The README's quick start runs as written (issue 29).

Every fenced ``bash`` block right after a ``<!-- quick-start -->`` line is run by bash with
``-euo pipefail`` from the repository root, as a user pastes it, with the active interpreter's
``bin`` first on PATH (``lgrasp6d``, ``python``). Paths under ``/tmp/`` are moved into the test's own
folder so runs do not collide or leave files. And every ``--scene S --prompt "..."`` in the README
names an object that scene has, so an example never asks for a mug that is not on the table.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from model.io.ga6d_io import Dataset

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARK = "<!-- quick-start -->"
BLOCK_LIMIT_S = 180  # the README promises under a minute on 2 cores; this leaves room for a loaded CI machine


def quick_start_blocks(text: str) -> list[str]:
    """The ``bash`` blocks that follow a quick-start mark (blank lines between them allowed)."""
    blocks = re.findall(re.escape(MARK) + r"\s*\n```bash\n(.*?)\n```", text, flags=re.S)
    assert text.count(MARK) == len(blocks), "a quick-start mark is not followed by a ```bash block"
    return blocks


BLOCKS = quick_start_blocks(README.read_text())


def test_the_readme_has_a_quick_start():
    assert len(BLOCKS) >= 3
    commands = " ".join(BLOCKS)
    for what in ("lgrasp6d sample", "lgrasp6d serve", "examples/robot_client.py", "examples/detect_cloud.py", "lgrasp6d lift"):
        assert what in commands, f"the quick start no longer shows {what}"


@pytest.mark.parametrize("block", BLOCKS, ids=[b.splitlines()[0][:40] for b in BLOCKS])
def test_a_quick_start_block_runs_as_written(block, tmp_path):
    script = block.replace("/tmp/", f"{tmp_path}/")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    started = time.monotonic()
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=BLOCK_LIMIT_S)
    took = time.monotonic() - started
    assert done.returncode == 0, f"exit {done.returncode} after {took:.0f} s:\n{block}\n--- stdout\n{done.stdout[-3000:]}" \
                                 f"\n--- stderr\n{done.stderr[-3000:]}"
    assert "Traceback" not in done.stderr, done.stderr[-3000:]


def test_every_example_prompt_names_an_object_of_its_scene():
    text = README.read_text()
    uses = re.findall(r'--scene (synth-[\w-]+) --prompt "([^"]+)"', text)
    assert uses, "the README names no demo scene with a prompt"
    scenes = Dataset(REPO / "scenes")
    for scene, prompt in uses:
        names = [" ".join(p.lower().split()[-2:]) for p in scenes.load_prompts(scene)]
        target = " ".join(prompt.lower().split()[-2:])
        assert target in names, f'the README asks {scene} for "{prompt}", but it holds {names}'
