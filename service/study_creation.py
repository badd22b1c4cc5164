"""Creating a study from a create request: protocol YAML text, a protocol object, or the name
of a shipped template, with field overrides (a slug, a title) laid over it.

The JSON API and the console's form both create studies here, so a protocol is refused the same
way whichever sent it: a :class:`~service.errors.FieldError` whose location is the protocol
field's path in the request (``protocol.planners.0.name``).
"""

from __future__ import annotations

from typing import Any

from sqlmodel import Session

from service.api.schemas import StudyCreate
from service.db.models import Study
from service.errors import FieldError
from service.studies import create_study
from service.study_protocol import ProtocolFileError, load_yaml_bounded, parse_protocol
from service.templates_catalog import template_text


def _yaml_text(body: StudyCreate) -> str:
    """The YAML text the request gives, or that of the template it names."""
    if body.protocol_yaml is not None:
        return body.protocol_yaml
    return template_text(body.template or "")


def protocol_from_request(body: StudyCreate) -> dict[str, Any]:
    """The protocol data of a create request, with overrides applied, before validation."""
    given = [k for k in ("protocol_yaml", "protocol", "template") if getattr(body, k) is not None]
    if len(given) != 1:
        raise FieldError(["protocol"], "give exactly one of protocol_yaml, protocol or template")
    if body.protocol is not None:
        data = dict(body.protocol)
    else:
        try:
            data = load_yaml_bounded(_yaml_text(body), "protocol_yaml")
        except ProtocolFileError as exc:
            raise FieldError(["protocol_yaml"], exc.rule) from exc
        if not isinstance(data, dict):
            raise FieldError(["protocol_yaml"], "must be a mapping of protocol fields")
    data.update(body.overrides)
    return data


def create_study_from_request(db: Session, body: StudyCreate, actor: str) -> Study:
    """Validate the request's protocol and create the study (flushed, not committed)."""
    try:
        protocol = parse_protocol(protocol_from_request(body))
    except ProtocolFileError as exc:
        loc = exc.field.replace("[", ".").replace("]", "").split(".")
        raise FieldError(["protocol", *loc], exc.rule) from exc
    return create_study(db, protocol, actor)
