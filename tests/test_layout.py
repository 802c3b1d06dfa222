"""The code's shape that the design card fixes: layers import downwards only, the viewer's panels
know only the session, nothing imports in a circle, and no product module outgrows one job."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("app", "annotate", "model")
LAYER = {"app": 2, "annotate": 1, "model": 0}  # app -> annotate -> model
PANELS = {p.stem for p in (REPO / "app" / "viewer" / "panels").glob("*_panel.py")}  # every panel, found by its name
MAX_VIEWER_LINES = 400
MAX_MODULE_LINES = 450


def _module(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _sources() -> dict[str, Path]:
    return {_module(p): p for pkg in PACKAGES for p in (REPO / pkg).rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """Project modules ``path`` imports at run time (``if TYPE_CHECKING:`` blocks count too: they show intent)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] in PACKAGES}


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    sources = _sources()
    return {mod: {m for m in _imports(path) if m in sources and m != mod} for mod, path in sources.items()}


def test_layers_import_downwards_only(graph):
    upward = [(a, b) for a, deps in graph.items() for b in deps if LAYER[b.split(".")[0]] > LAYER[a.split(".")[0]]]
    assert not upward, f"imports against app -> annotate -> model: {upward}"


def test_no_import_cycles(graph):
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                pytest.fail("import cycle: " + " -> ".join(path[path.index(dep):] + [dep]))
            if dep not in state:
                visit(dep, path + [dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])


def _room(module: str) -> str:
    """The folder (package) a module lives in: ``model.sampling.pipeline`` -> ``model.sampling``."""
    path = REPO.joinpath(*module.split("."))
    return module if (path / "__init__.py").is_file() else module.rsplit(".", 1)[0]


def test_sibling_rooms_import_in_one_direction(graph):
    """Between two subpackages of one folder (``model.sampling`` and ``model.network``, ``annotate.doubt`` and
    ``annotate.review``) imports go one way; a package and its own subpackages may use each other (``app.api`` composes
    ``app.api.routers``, which use its shared modules)."""
    rooms: dict[str, set[str]] = {}
    for a, deps in graph.items():
        for b in deps:
            ra, rb = _room(a), _room(b)
            if ra != rb and ra.rsplit(".", 1)[0] == rb.rsplit(".", 1)[0] and "." in ra and "." in rb:
                rooms.setdefault(ra, set()).add(rb)
    both = sorted({tuple(sorted((a, b))) for a, deps in rooms.items() for b in deps if a in rooms.get(b, ())})
    assert not both, f"sibling packages importing each other: {both}"
    assert rooms["model.sampling"] >= {"model.network", "model.geometry"} and "model.sampling" not in rooms["model.network"]


def _viewer_deps(graph, module: str) -> set[str]:
    """The viewer modules ``module`` imports, by file name (``app.viewer.panels.scene_panel`` -> ``scene_panel``)."""
    return {d.rsplit(".", 1)[-1] for d in graph[module] if d.startswith("app.viewer.")}


def test_viewer_panels_know_only_the_session(graph):
    assert {"scene_panel", "prompt_panel", "results_panel", "annotate_panel", "label_panel", "reach_panel"} <= PANELS
    for panel in sorted(PANELS):
        deps = _viewer_deps(graph, f"app.viewer.panels.{panel}")
        assert not deps & PANELS, f"{panel} imports another panel: {deps & PANELS}"
        assert "tab" not in deps and "main" not in deps, f"{panel} imports what composes it"
    assert not _viewer_deps(graph, "app.viewer.session") & PANELS, "the session must not know its panels"


MAX_MODULES_PER_FOLDER = 12


def test_no_folder_holds_more_than_a_dozen_modules():
    """Rooms, not one hall: a folder of the product holds at most a dozen modules of its own (subpackages aside)."""
    crowded = {}
    for pkg in PACKAGES:  # app/commands is the CLI's registry, one module per subcommand, and may hold more
        for folder in [REPO / pkg, *[p.parent for p in (REPO / pkg).rglob("__init__.py")]]:
            n = len([p for p in folder.glob("*.py") if p.name != "__init__.py"])
            if n > MAX_MODULES_PER_FOLDER and folder != REPO / "app" / "commands":
                crowded[str(folder.relative_to(REPO))] = n
    assert not crowded, f"folders over {MAX_MODULES_PER_FOLDER} modules: {crowded}"


def test_every_subpackage_says_what_it_holds():
    """Each subpackage has an ``__init__`` with a docstring, the line the README's "Where things live" repeats."""
    missing = [str(p.parent.relative_to(REPO)) for pkg in PACKAGES for p in (REPO / pkg).rglob("__init__.py")
               if p.parent != REPO / pkg and not ast.get_docstring(ast.parse(p.read_text()))]
    assert not missing, f"subpackages without a docstring: {missing}"


def test_modules_stay_small():
    sizes = {mod: len(p.read_text().splitlines()) for mod, p in _sources().items()}
    viewer = {m: n for m, n in sizes.items() if m.startswith("app.viewer") and n > MAX_VIEWER_LINES}
    assert not viewer, f"viewer modules over {MAX_VIEWER_LINES} lines: {viewer}"
    big = {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES}
    assert not big, f"product modules over {MAX_MODULE_LINES} lines: {big}"


@pytest.mark.parametrize("rule", [
    "the prompt is empty",  # the message every front end shows (model.sampling.plan.prompt_text)
    "DDPM runs all {T} steps (got",  # the sampler / steps rule (model.sampling.diffusion.sampler_times)
    "needs at least one negative prompt",  # the negative-mode rule (model.sampling.plan.resolve_negatives)
    "acts on the anchor; this checkpoint",  # a form that needs the anchor (model.sampling.plan.resolve_form)
    "def needed_widths",  # the labels' width rule (model.geometry.gripper)
    "COALESCE(q.doubt",  # the queue's order and the unscored rule (annotate.review.statuses)
    "the loss is not finite",  # the training-run skeleton (model.training.run_loop.run_steps)
    "cache.get(sid, cloud)",  # the cache-or-encode loop (model.training.token_cache.encode_scenes)
])
def test_each_rule_has_one_home(rule):
    """A rule written in two places drifts apart; each of these is written once in the product code."""
    homes = [m for m, path in _sources().items() if rule in path.read_text()]
    assert len(homes) == 1, f"{rule!r} is written in {homes or 'no module'}"
