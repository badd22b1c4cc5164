"""Every JSON operation of the API says what it answers: its OpenAPI document declares, for each
success status, a response schema that names the fields (a response model), never an empty
schema or a bare object. ``service/web/static/tablet.js`` and ``runner.js``, scripts and the
fuzzer (:mod:`tests.service.test_openapi_fuzz`, which checks answers against these schemas)
read the document, so a route answering a bare ``dict`` would leave them nothing to check.

The check walks every operation of the app, whoever's router it is in; the operations that
answer something other than JSON are listed in :data:`NOT_JSON`, each with its reason.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from service.app import create_app
from service.settings import Settings

NOT_JSON = {
    ("GET", "/api/studies/{study_id}/export.csv"): "the tidy export: a CSV download",
    ("GET", "/api/studies/{study_id}/trials.csv"): "the trial export: a CSV download",
    ("GET", "/api/studies/{study_id}/forms.csv"): "pre/post ratings and choices: a CSV download",
    ("GET", "/api/studies/{study_id}/free_text.csv"): "free-text answers: a CSV download",
    ("GET", "/api/studies/{study_id}/rankings.csv"): "rankings: a CSV download",
    ("GET", "/api/studies/{study_id}/protocol"): "the study's protocol as its YAML text",
    ("GET", "/api/studies/{study_id}/analysis/files/{name}"): "a table or figure file download",
}
"""Operations whose answer is a file or text, not JSON: exempt, with the reason."""

JSON = "application/json"
SCALARS = frozenset({"string", "integer", "number", "boolean", "null"})


@pytest.fixture(scope="module")
def document(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The app's OpenAPI document (building it opens no database)."""
    data_dir = tmp_path_factory.mktemp("openapi") / "data"
    return create_app(Settings(data_dir=Path(data_dir))).openapi()


def _operations(document: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    return [
        (method.upper(), path, operation)
        for path, operations in document["paths"].items()
        for method, operation in operations.items()
    ]


def says_what(schema: dict[str, Any], components: dict[str, Any], seen: frozenset[str]) -> bool:
    """Whether ``schema`` describes its values: a scalar, an array of described items, an
    object with properties (or with described values, as ``dict[str, int]``), or a choice of
    described schemas; an empty schema or an object of anything says nothing."""
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        return name in seen or says_what(components[name], components, seen | {name})
    for choice in ("oneOf", "anyOf", "allOf"):
        if choice in schema:
            return all(says_what(s, components, seen) for s in schema[choice])
    kind = schema.get("type")
    if kind == "array":
        return says_what(schema.get("items", {}), components, seen)
    if kind == "object" or "properties" in schema:
        values = schema.get("additionalProperties")
        described_values = isinstance(values, dict) and says_what(values, components, seen)
        return bool(schema.get("properties")) or described_values
    return kind in SCALARS


def test_the_check_tells_a_model_from_a_bare_object() -> None:
    components = {"Out": {"type": "object", "properties": {"id": {"type": "integer"}}}}
    assert says_what({"$ref": "#/components/schemas/Out"}, components, frozenset())
    assert says_what({"type": "array", "items": {"type": "string"}}, components, frozenset())
    counts = {"type": "object", "additionalProperties": {"type": "integer"}}
    assert says_what(counts, components, frozenset())
    for bare in ({}, {"type": "object"}, {"type": "object", "additionalProperties": True}):
        assert not says_what(bare, components, frozenset())
        assert not says_what({"type": "array", "items": bare}, components, frozenset())
        assert not says_what({"anyOf": [bare, {"type": "null"}]}, components, frozenset())


def test_every_json_operation_declares_a_response_model(document: dict[str, Any]) -> None:
    components = document.get("components", {}).get("schemas", {})
    undeclared = []
    for method, path, operation in _operations(document):
        if (method, path) in NOT_JSON:
            continue
        successes = {s: r for s, r in operation["responses"].items() if s.startswith("2")}
        if not successes:
            undeclared.append(f"{method} {path}: no success response")
        for status, response in successes.items():
            content = response.get("content")
            if content is None:
                if status != "204":
                    undeclared.append(f"{method} {path} {status}: no body, yet not 204")
                continue
            schema = content.get(JSON, {}).get("schema", {})
            if not says_what(schema, components, frozenset()):
                undeclared.append(f"{method} {path} {status}: {schema or 'no JSON schema'}")
    assert undeclared == []


def test_the_exemptions_name_operations_that_exist(document: dict[str, Any]) -> None:
    operations = {(method, path) for method, path, _ in _operations(document)}
    assert set(NOT_JSON) <= operations
