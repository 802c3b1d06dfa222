"""The REST contract only grows: the OpenAPI document still holds everything ``openapi_before.json`` held.

``openapi_before.json`` is the document as it was before the service was split into routers
(issue 16). Robots and scripts (``examples/robot_client.py``, generated clients) depend on the
paths, methods, operation ids, parameters (name, location, required, schema), request bodies and
response codes and schemas, so those must stay exactly as they were. Free text (``description``,
``summary``) is prose for people reading ``/docs``, so it may be added or reworded. New paths,
methods, response codes, component schemas and operation keys (``tags``, say) are additions no
client can trip over; a JSON schema itself may only gain descriptions and new optional
``properties`` (a field an old client does not send or read), since any other new key
(``required``, ``maxLength``, ...) would change what it accepts.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from app.api.service import ServiceState, create_app
from app.clouds.scene_sources import open_source

REPO = Path(__file__).resolve().parents[3]
BEFORE = Path(__file__).with_name("openapi_before.json")
PROSE = {"description", "summary"}


def _by_name(parameters: list[dict]) -> dict[str, dict]:
    """Parameters keyed by location and name, so that their order does not matter."""
    return {f"{p['in']}:{p['name']}": p for p in parameters}


def missing(have: Any, want: Any, where: tuple[str, ...] = (), strict: bool = False) -> list[str]:
    """What ``have`` lacks of ``want``, one line each, naming the keys down to where they differ.

    Prose keys are ignored. Outside a JSON schema ``have`` may hold keys ``want`` lacks; inside one
    (``strict``) it may only add prose.
    """
    at = " > ".join(where) or "the document"
    if isinstance(want, dict) and isinstance(have, dict):
        problems = []
        for key, value in want.items():
            if key in PROSE and isinstance(value, str):
                continue
            if key not in have:
                problems.append(f"{' > '.join((*where, key))}: missing")
            elif key == "parameters":
                problems += _parameters(have[key], value, (*where, key))
            else:
                inner = strict or key == "schema" or where == ("components", "schemas")
                problems += missing(have[key], value, (*where, key), inner)
        if strict and where[-1:] != ("properties",):  # a new optional field is an addition; a new "required" entry is not
            problems += [f"{at}: added to a schema: {key}" for key in sorted(have.keys() - want.keys() - PROSE)]
        return problems
    if isinstance(want, list) and isinstance(have, list) and len(want) == len(have):
        return [p for i, (h, w) in enumerate(zip(have, want)) for p in missing(h, w, (*where, f"[{i}]"), strict)]
    return [] if have == want else [f"{at}: was {json.dumps(want)}, now {json.dumps(have)}"]


def _parameters(have: list[dict], want: list[dict], where: tuple[str, ...]) -> list[str]:
    """Every old parameter is still there, unchanged; a new one must be optional."""
    have_by, want_by = _by_name(have), _by_name(want)
    added = [f"{' > '.join((*where, key))}: a new required parameter"
             for key in sorted(have_by.keys() - want_by.keys()) if have_by[key].get("required")]
    return added + missing(have_by, want_by, where)


def truthful_errors(before: dict) -> dict:
    """``before`` with its one correction applied: 422 bodies are ErrorOut, not FastAPI's HTTPValidationError.

    The old document said every 422 was a list of field errors, but the service has always also
    answered 422s with a string ``detail`` (a capture it cannot read, a decision on a grasp that
    does not exist); schemathesis caught the mismatch (issue 20). ErrorOut's ``detail`` is a string
    or that list, so every body that matched the old schema matches it, and the clients we ship
    (the dashboard, examples/robot_client.py) already handled both. The old error components go.
    """
    doc = json.loads(json.dumps(before))
    for methods in doc["paths"].values():
        for operation in methods.values():
            body = operation.get("responses", {}).get("422", {}).get("content", {}).get("application/json", {})
            if body.get("schema", {}).get("$ref") == "#/components/schemas/HTTPValidationError":
                body["schema"]["$ref"] = "#/components/schemas/ErrorOut"
    for name in ("HTTPValidationError", "ValidationError"):
        doc.get("components", {}).get("schemas", {}).pop(name, None)
    return doc


def test_the_openapi_document_only_grows():
    now = create_app(ServiceState(source=open_source(REPO / "scenes"), detector=None)).openapi()
    problems = missing(now, truthful_errors(json.loads(BEFORE.read_text())))
    assert not problems, "the API changed for its clients:\n" + "\n".join(problems)


def test_the_check_catches_changes_and_lets_prose_and_additions_through():
    before = {"paths": {"/a": {"get": {"summary": "A", "parameters": [{"in": "query", "name": "q", "required": False,
                                                                      "schema": {"type": "string"}}]}}}}
    grown = {"paths": {"/a": {"get": {"summary": "The A", "description": "why", "tags": ["a"],
                                      "parameters": [{"in": "query", "name": "q", "required": False,
                                                      "schema": {"type": "string", "description": "a filter"}},
                                                     {"in": "query", "name": "extra", "schema": {"type": "integer"}}]}},
                       "/b": {}}}
    assert missing(grown, before) == []
    tightened = json.loads(json.dumps(before))
    tightened["paths"]["/a"]["get"]["parameters"][0]["schema"]["maxLength"] = 3
    assert missing(tightened, before) == ["paths > /a > get > parameters > query:q > schema: added to a schema: maxLength"]
    retyped = json.loads(json.dumps(before))
    retyped["paths"]["/a"]["get"]["parameters"][0]["schema"]["type"] = "integer"
    assert missing(retyped, before) == ['paths > /a > get > parameters > query:q > schema > type: was "string", now "integer"']
    required = json.loads(json.dumps(grown))
    required["paths"]["/a"]["get"]["parameters"][1]["required"] = True
    assert missing(required, before) == ["paths > /a > get > parameters > query:extra: a new required parameter"]
    assert missing({"paths": {}}, before) == ["paths > /a: missing"]
    body = {"components": {"schemas": {"R": {"properties": {"a": {"type": "string"}}, "required": ["a"]}}}}
    field = json.loads(json.dumps(body))
    field["components"]["schemas"]["R"]["properties"]["b"] = {"type": "integer"}
    assert missing(field, body) == [], "a new optional field is an addition"
    field["components"]["schemas"]["R"]["required"].append("b")
    assert missing(field, body) == ['components > schemas > R > required: was ["a"], now ["a", "b"]']
