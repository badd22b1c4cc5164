"""Exports that travel with the data: a codebook, a Psych-DS style description, Parquet.

Someone opening ``tidy.csv`` years later must be able to tell what every column means, which
values it may hold and how the questionnaire was scored without access to the running service;
the codebook and ``dataset_description.json`` carry exactly that, derived from the instrument
and the data itself so that they cannot drift from what was exported.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analysis.tidy import COLUMN_DESCRIPTIONS, COLUMNS, TidyData, score_descriptions

_TYPES = {
    "repetition": "integer",
    "raw": "integer",
    "coded": "integer",
    "reversed": "boolean",
    "submitted_at": "datetime (ISO 8601)",
}
_ENUMERATED = ("scenario", "approach", "planner", "instrument", "item")


def _allowed(data: TidyData, column: str) -> Any:
    scale = data.instrument.scale
    if column in ("raw", "coded"):
        return {"min": scale.min, "max": scale.max}
    if column == "reversed":
        return [True, False]
    if column == "item":
        return data.items
    if column in _ENUMERATED:
        return [str(v) for v in data.frame[column].unique()]
    return None


def codebook_dict(data: TidyData) -> dict[str, Any]:
    """Every column (type, description, allowed values) and the instrument with its items."""
    columns = []
    for column in COLUMNS:
        entry = {
            "name": column,
            "type": _TYPES.get(column, "string"),
            "description": COLUMN_DESCRIPTIONS[column],
        }
        allowed = _allowed(data, column)
        if allowed is not None:
            entry["allowed"] = allowed
        columns.append(entry)
    instrument = data.instrument.to_dict()
    instrument["coding"] = "coded = raw, or min + max - raw where reversed is true"
    instrument["scores"] = score_descriptions(data.instrument)
    return {
        "format": "navstudy tidy export: one row per item response",
        "columns": columns,
        "instrument": instrument,
    }


def dataset_description(
    data: TidyData, name: str | None = None, description: str | None = None
) -> dict[str, Any]:
    """A Psych-DS ``dataset_description.json`` (schema.org Dataset with variableMeasured)."""
    study = str(data.frame["study"].iloc[0])
    variables = []
    for column in codebook_dict(data)["columns"]:
        variable: dict[str, Any] = {
            "@type": "PropertyValue",
            "name": column["name"],
            "description": column["description"],
        }
        allowed = column.get("allowed")
        if isinstance(allowed, dict):
            variable["minValue"], variable["maxValue"] = allowed["min"], allowed["max"]
        elif allowed is not None:
            variable["value"] = allowed
        variables.append(variable)
    return {
        "@context": "https://schema.org/",
        "@type": "Dataset",
        "name": name or f"navstudy study {study}",
        "description": description
        or (
            f"Questionnaire responses ({data.instrument.title}, instrument {data.instrument.id} "
            f"v{data.instrument.version}) after trials of social robot navigation with planners "
            f"{', '.join(data.planners)} in scenarios {', '.join(data.scenarios)}; "
            f"{data.n_participants} participants, one row per item response."
        ),
        "variableMeasured": variables,
    }


def codebook(
    data: TidyData,
    out_dir: str | Path,
    name: str | None = None,
    description: str | None = None,
) -> list[Path]:
    """Write ``codebook.json`` and ``dataset_description.json`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    documents = {
        "codebook.json": codebook_dict(data),
        "dataset_description.json": dataset_description(data, name, description),
    }
    written = []
    for filename, document in documents.items():
        path = out / filename
        path.write_text(json.dumps(document, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        written.append(path)
    return written


def write_parquet(data: TidyData, out_dir: str | Path) -> Path:
    """``tidy.parquet``: the tidy data with the types the analysis gave it."""
    path = Path(out_dir) / "tidy.parquet"
    data.frame.to_parquet(path, index=False)
    return path
