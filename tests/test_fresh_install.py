"""The product runs on what pyproject.toml declares, and on nothing that only the tests install.

* Static (fast): every top-level third-party module that ``model/``, ``annotate/`` or ``app/``
  imports (read with ``ast``) belongs to a distribution in ``[project].dependencies``; an import
  inside ``try: ... except ImportError`` is an optional extra (``open_clip``) and may be missing;
  no product module imports a test-only package (the ``test`` extra: pytest, hypothesis, httpx,
  diffusers).
* Fresh install (about 4 min): a new venv, ``pip install -c constraints.txt`` of a copy of the
  repository (not editable, no test extra), then every module of the installed ``model``,
  ``annotate`` and ``app`` is imported from a folder outside the repository, all failures reported
  at once. Then the test extra, from the same pins, and in that venv the schemathesis test and a
  headless-Chromium viewer test: the two that broke when a fresh resolution picked pytest 9.2
  (issue 29), so a pin set that no longer installs or passes on a fresh machine shows here, in CI. The
  copy keeps setuptools' in-tree ``build/`` (which can hold stale modules) out of the repository.
  Skipped, with the reason, when pip cannot reach the package index.
"""

from __future__ import annotations

import ast
import importlib.metadata as md
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PRODUCT = ("model", "annotate", "app")
TEST_ONLY_TOPS = {"pytest", "_pytest", "hypothesis", "httpx", "diffusers"}
IMPORT_ERRORS = {"ImportError", "ModuleNotFoundError"}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(requirement: str) -> str:
    """``"viser[urdf]==1.1.1"`` -> ``"viser"`` (normalised)."""
    return _norm(re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)[1])


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())["project"]


def _guarded(tree: ast.AST) -> set[int]:
    """ids of the nodes inside the body of a ``try`` that catches ImportError / ModuleNotFoundError."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
            h.type is not None and any(isinstance(n, ast.Name) and n.id in IMPORT_ERRORS for n in ast.walk(h.type))
            for h in node.handlers
        ):
            out.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return out


def product_imports() -> dict[str, list[tuple[str, bool]]]:
    """Third-party top-level module -> [("file:line", guarded)] over every product source file."""
    found: dict[str, list[tuple[str, bool]]] = {}
    for pkg in PRODUCT:
        for path in sorted((REPO / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(), str(path))
            guarded = _guarded(tree)
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    top = name.partition(".")[0]
                    if top in PRODUCT or top in sys.stdlib_module_names or top == "__future__":
                        continue
                    found.setdefault(top, []).append((f"{path.relative_to(REPO)}:{node.lineno}", id(node) in guarded))
    return found


def _distributions(top: str, index: dict[str, list[str]]) -> set[str]:
    """The installed distributions providing module ``top`` (normalised names); empty when not installed."""
    if top in index:
        return {_norm(d) for d in index[top]}
    spec = importlib.util.find_spec(top)  # e.g. pinocchio: pin installs it under cmeel.prefix/, reached by a .pth
    if spec is None or not spec.origin:
        return set()
    origin = Path(spec.origin).resolve()
    return {_norm(d.metadata["Name"]) for d in md.distributions()
            if any(f.name == origin.name and Path(d.locate_file(f)).resolve() == origin for f in d.files or ())}


def test_every_third_party_import_of_the_product_is_declared_and_none_is_test_only():
    imports = product_imports()
    assert {"numpy", "torch", "viser", "open3d"} <= set(imports)  # the audit sees the product's imports
    assert all(guarded for _, guarded in imports["open_clip"])  # the one optional extra stays optional
    project = _pyproject()
    declared = {_requirement_name(r) for r in project["dependencies"]}
    index = md.packages_distributions()
    test_only = {_requirement_name(r) for r in project["optional-dependencies"]["test"]}
    test_tops = TEST_ONLY_TOPS | {top for top, dists in index.items() if {_norm(d) for d in dists} & test_only}

    undeclared, test_imports = [], []
    for top, sites in sorted(imports.items()):
        where = ", ".join(site for site, _ in sites[:3]) + (f" (+{len(sites) - 3})" if len(sites) > 3 else "")
        if top in test_tops:
            test_imports.append(f"{top}: {where}")
            continue
        if all(guarded for _, guarded in sites):
            continue  # optional: the product says what to install when it is missing
        dists = _distributions(top, index)
        if not dists & declared:
            undeclared.append(f"{top} (from {', '.join(sorted(dists)) or 'no installed distribution'}): {where}")
    assert not undeclared, "imported by the product but not in [project].dependencies:\n" + "\n".join(undeclared)
    assert not test_imports, "product modules import test-only packages:\n" + "\n".join(test_imports)


# ----------------------------------------------------------------------------- fresh venv

# What pip prints when the index cannot be reached (no network, no proxy, DNS down).
NETWORK_ERRORS = ("NewConnectionError", "Failed to establish a new connection", "Temporary failure in name resolution",
                  "Name or service not known", "Network is unreachable", "No route to host", "ConnectTimeoutError",
                  "ProxyError", "Max retries exceeded", "ReadTimeoutError")

# Run by the venv's python with -I (no cwd, no PYTHONPATH, no user site on sys.path), from a folder
# outside the repository: it can only import the installed copy.
IMPORT_EVERY_MODULE = r"""
import importlib, json, pkgutil, traceback
imported, failures = [], {}
for name in ("model", "annotate", "app"):
    try:
        pkg = importlib.import_module(name)
    except BaseException:
        failures[name] = traceback.format_exc()
        continue
    imported.append(name)
    def onerror(mod):
        failures[mod] = traceback.format_exc()
    for info in pkgutil.walk_packages(pkg.__path__, name + ".", onerror=onerror):
        try:
            importlib.import_module(info.name)
            imported.append(info.name)
        except BaseException:
            failures[info.name] = traceback.format_exc()
report = {"imported": imported, "failures": failures}
if "model" in imported:
    import model
    report["model_file"] = model.__file__
try:  # without the repository's checkpoints/ folder the front ends fall back to browsing, not crash
    from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT, load_detector
    detector, why = load_detector(None, "cpu")
    report["default_checkpoint"] = {"path": str(DEFAULT_CHECKPOINT), "exists": DEFAULT_CHECKPOINT.is_file(),
                                    "loaded": detector is not None, "why": why}
except BaseException:
    failures["load_detector(None)"] = traceback.format_exc()
print("REPORT " + json.dumps(report))
"""


def _source_copy(dest: Path) -> Path:
    """The repository as ``pip install <repo>`` sees it, minus VCS, caches and build output."""
    top_level = {".git", ".venv", "build", "dist", "runs", "data", ".benchmarks", ".pytest_cache", ".hypothesis"}

    def ignore(folder: str, names: list[str]) -> set[str]:
        skip = {n for n in names if n == "__pycache__" or n.endswith((".pyc", ".egg-info"))}
        return skip | (top_level & set(names) if Path(folder) == REPO else set())

    shutil.copytree(REPO, dest, ignore=ignore)
    return dest


def _expected_modules(src: Path) -> set[str]:
    out = set()
    for pkg in PRODUCT:
        for path in (src / pkg).rglob("*.py"):
            parts = path.relative_to(src).with_suffix("").parts
            out.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


# What a fresh resolution broke before (issue 29): run in the pinned venv, with the test extra.
PINNED_SET_TESTS = ("tests/reliability/test_schemathesis_api.py",
                    "tests/app/viewer/test_browser.py::test_chromium_renders_the_scene_and_the_detected_grippers")


def _pip_install(python: Path, target: str, src: Path, env: dict) -> None:
    """``pip install -c constraints.txt TARGET`` into the venv; skip when the index cannot be reached, fail otherwise."""
    # few, short retries so an offline machine skips quickly
    pip = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                          "--retries", "2", "--timeout", "60", "-c", str(src / "constraints.txt"), target],
                         cwd=src.parent, env=env, capture_output=True, text=True, timeout=1800)
    if pip.returncode != 0:
        log = pip.stdout + pip.stderr
        if any(marker in log for marker in NETWORK_ERRORS):
            pytest.skip(f"pip cannot reach the package index, so no fresh install can be built: {log.strip()[-400:]}")
        pytest.fail(f"pip install -c constraints.txt {target} failed (exit {pip.returncode}):\n{log[-4000:]}")


def test_the_constraints_pin_every_declared_dependency_exactly():
    """Both README commands install with ``-c constraints.txt``: each package is pinned once, to one version."""
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version and not re.search(r"[<>~!*+]", version), f"not an exact pin: {line}"
            assert _norm(name) not in pins, f"{name} pinned twice"
            pins[_norm(name)] = version
    project = _pyproject()
    extras = project["optional-dependencies"]
    for requirement in project["dependencies"] + extras["test"] + extras["ray"]:
        assert _requirement_name(requirement) in pins, f"{requirement} is declared but not pinned in constraints.txt"
    assert pins["torch"] == "2.13.0"
    readme = (REPO / "README.md").read_text()
    assert readme.count("pip install -c constraints.txt -e .") == 1 and readme.count('pip install -c constraints.txt -e ".[test]"') == 1
    assert 'pip install -c constraints.txt -e ".[test]"' in (REPO / ".ci" / "run").read_text()


def test_a_pinned_install_imports_every_product_module_and_passes_what_broke(tmp_path):
    started = time.monotonic()
    src = _source_copy(tmp_path / "src")
    venv = tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    try:
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env, capture_output=True, timeout=300)
        python = venv / "bin" / "python"
        # not editable, no test extra, the committed pins; the pip cache is used
        _pip_install(python, str(src), src, env)
        installed = time.monotonic()

        outside = tmp_path / "elsewhere"
        outside.mkdir()
        assert REPO not in outside.resolve().parents
        run = subprocess.run([str(python), "-I", "-c", IMPORT_EVERY_MODULE], cwd=outside, env=env,
                             capture_output=True, text=True, timeout=600)
        lines = [line for line in run.stdout.splitlines() if line.startswith("REPORT ")]
        assert run.returncode == 0 and lines, f"the import script crashed (exit {run.returncode}):\n{run.stderr[-4000:]}"
        report = json.loads(lines[-1][len("REPORT "):])
        print(f"fresh install: pip {installed - started:.0f} s, imports {time.monotonic() - installed:.0f} s, "
              f"{len(report['imported'])} modules")

        failures = report["failures"]
        assert not failures, f"{len(failures)} modules fail to import after a plain `pip install .`:\n\n" + "\n\n".join(
            f"--- {name}\n{tb.strip()}" for name, tb in sorted(failures.items()))
        site = Path(report["model_file"]).resolve()
        assert venv.resolve() in site.parents, f"imported the repository's model/, not the installed one: {site}"
        missing = _expected_modules(src) - set(report["imported"])
        assert not missing, f"modules in the source tree but not in the installed package: {sorted(missing)}"
        ckpt = report["default_checkpoint"]
        assert ckpt["loaded"] == ckpt["exists"] and (ckpt["exists"] or "no default checkpoint" in ckpt["why"]), ckpt

        # the test extra from the same pins, and there the tests that a fresh resolution broke
        _pip_install(python, f"{src}[test]", src, env)
        pinned = subprocess.run([str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", *PINNED_SET_TESTS],
                                cwd=src, env=env, capture_output=True, text=True, timeout=900)
        summary = pinned.stdout.strip().splitlines()[-1] if pinned.stdout.strip() else ""
        print(f"in the pinned venv: {summary}")
        assert pinned.returncode == 0, f"the pinned venv fails (exit {pinned.returncode}):\n{pinned.stdout[-6000:]}\n{pinned.stderr[-2000:]}"
        passed = int(re.search(r"(\d+) passed", summary)[1]) if re.search(r"(\d+) passed", summary) else 0
        needed = len(PINNED_SET_TESTS) if shutil.which("chromium") or shutil.which("chromium-browser") else 1
        assert passed >= needed, f"only {passed} of {len(PINNED_SET_TESTS)} ran in the pinned venv: {summary}"
    finally:
        shutil.rmtree(venv, ignore_errors=True)  # about 3 GB; pytest keeps the last runs' tmp folders
