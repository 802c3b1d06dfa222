"""Property-based testing of the REST service against its own OpenAPI document (schemathesis).

Every operation the document lists is called with bodies, paths and queries generated from the
document (valid and invalid ones), in-process through ASGI: nothing listens on a socket. Each
answer must be no server error, a status the document lists, and a body that matches its schema.
``LGRASP6D_SCHEMATHESIS_EXAMPLES`` sets the examples per operation (CI default 25).

Detection is the one expensive call (n up to 1,024 grasps of up to 200 steps is within bounds):
generated detection bodies keep their shape but sample at most 4 grasps of 2 steps, so the run
stays bounded; the bounds themselves are tested in tests/app/test_sample_cli.py.

One check is left out: *positive data acceptance* (every schema-valid body must be accepted). A
body can match the schema and still be wrong in ways JSON Schema does not say — a 4 x 4 pose that
is not rigid, a decision on a grasp that does not exist, a capture whose bytes are no image — and
those are 422s naming the problem, whose status and body the other checks still validate. The
document's schemas may not be tightened either (tests/app/api/test_openapi.py: the contract only
grows).

The operations are walked with schemathesis's own API (``get_all_operations`` and each operation's
``as_strategy``), not with its pytest plugin: the plugin's lazy ``from_fixture`` loader rewrites
pytest's private ``Function._nodeid``, which pytest 9.2 no longer has, so with pytest 9.2 and
schemathesis 4.32.5 the plugin errored before its first request (issue 29). Every operation is
still tested with generated valid and invalid requests; a failure names the operation.
"""

from __future__ import annotations

import os

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is not installed (pip install -e '.[test]')")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from schemathesis.checks import positive_data_acceptance  # noqa: E402
from schemathesis.generation import GenerationMode  # noqa: E402

from app.api.service import ServiceState, create_app  # noqa: E402
from app.ik.base_pose import DEFAULT_T_BASE_CAMERA  # noqa: E402
from app.ik.robot import load_robot  # noqa: E402
from app.clouds.scene_sources import open_source  # noqa: E402
from model.sampling.detector import Detector  # noqa: E402

EXAMPLES = int(os.environ.get("LGRASP6D_SCHEMATHESIS_EXAMPLES", "25"))
CHEAP = {"n": 4, "steps": 2, "oversample": 2}


@pytest.fixture(scope="module")
def api_schema(ckpt, synth_root, tmp_path_factory):
    """The service on lifted synthetic scenes with their review store and the tiny model, as schemathesis sees it."""
    from annotate.lift_job import lift_dataset
    from annotate.review.review_store import ReviewStore

    out = tmp_path_factory.mktemp("schemathesis-lifted")
    lift_dataset(synth_root, out, progress=False)
    state = ServiceState(open_source(out), Detector.from_checkpoint(ckpt), store=ReviewStore(out / "review.sqlite"),
                         robot=load_robot(), T_base_camera=DEFAULT_T_BASE_CAMERA)
    return schemathesis.openapi.from_asgi("/openapi.json", create_app(state))


def _cheap(case) -> None:
    """Keep a generated detection body's shape, but make its sampling cheap (see the module docstring)."""
    body = case.body
    if isinstance(body, dict):
        for key, cap in CHEAP.items():
            if isinstance(body.get(key), int) and not isinstance(body.get(key), bool) and body[key] > cap:
                body[key] = cap
        if body.get("sampler") == "ddpm":
            body["sampler"] = "ddim"


def _strategies(operation):
    """Valid and invalid requests for one operation (an operation with nothing to negate has only valid ones)."""
    out = [operation.as_strategy(GenerationMode.POSITIVE)]
    try:
        out.append(operation.as_strategy(GenerationMode.NEGATIVE))
    except Exception:  # noqa: BLE001 - schemathesis refuses to negate an operation without parameters
        pass
    return st.one_of(out)


def _check_operation(operation) -> None:
    """``EXAMPLES`` generated requests to ``operation``, each answered as its document says (raises on the first that is not)."""

    @given(case=_strategies(operation))
    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    def check(case) -> None:
        if operation.path.startswith("/detect"):
            _cheap(case)
        case.call_and_validate(excluded_checks=[positive_data_acceptance])

    check()


def test_every_operation_answers_as_documented(api_schema):
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 11, f"the document lists only {len(operations)} operations"
    failures = {}
    for operation in operations:
        try:
            _check_operation(operation)
        except Exception as exc:  # noqa: BLE001 - every operation is tried; all failures are reported together
            failures[operation.label] = f"{type(exc).__name__}: {exc}"
    assert not failures, f"{len(failures)} of {len(operations)} operations answered against their document:\n\n" + \
        "\n\n".join(f"--- {label}\n{why[:3000]}" for label, why in failures.items())
