"""Protocol files: the shipped study, and refusals that name the field and the rule."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from questionnaires import available_instruments
from service.study_protocol import ProtocolFileError, load_protocol, parse_protocol

SHIPPED = Path(__file__).resolve().parents[2] / "protocols" / "frontal-approach.yaml"


def test_the_papers_study_is_shipped() -> None:
    protocol = load_protocol(SHIPPED)
    assert [p.name for p in protocol.planners] == ["multimodal", "lidar", "move_base"]
    assert "rgb" not in [p.name for p in protocol.planners]
    assert "RGB-only planner is left out" in SHIPPED.read_text()
    assert protocol.scenarios[1].approaches == ["direct", "diverge", "one_side"]
    assert protocol.instrument == "pirk2022-social-navigation"
    assert protocol.counterbalancing == "williams"


@pytest.mark.parametrize(
    ("path", "value", "field", "rule"),
    [
        (["seed"], -1, "seed", "greater than or equal to 0"),
        (["goal_distance_m"], 0, "goal_distance_m", "greater than 0"),
        (["planners", 0, "kind"], "neural", "planners[0].kind", "'learned', 'classical'"),
        (["planners", 0, "modality"], None, "planners[0]", "needs a modality"),
        (["planners", 2, "name"], "lidar", "planners", "repeated: ['lidar']"),
        (["scenarios", 1, "approaches"], ["frontal"], "scenarios[1]", "does not belong"),
        (["scenarios", 0, "name"], "three_person", "scenarios[0].name", "one_person"),
        (["instrument"], "nope", "instrument", "not a shipped instrument"),
        (["counterbalancing"], "random", "counterbalancing", "'williams' or 'none'"),
        (["repetitions"], 0, "repetitions", "greater than or equal to 1"),
        (["colour"], "red", "colour", "Extra inputs are not permitted"),
    ],
)
def test_broken_protocols_name_field_and_rule(path: list, value, field: str, rule: str) -> None:
    data = yaml.safe_load(SHIPPED.read_text())
    target = data
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    with pytest.raises(ProtocolFileError) as error:
        parse_protocol(data)
    assert error.value.field == field
    assert rule in error.value.rule


@pytest.mark.parametrize(
    "instrument",
    [
        "../../etc/passwd",
        "/etc/passwd",
        str(SHIPPED),  # an existing YAML file on the server
        str(
            SHIPPED.parents[1]
            / "questionnaires"
            / "instruments"
            / "pirk2022-social-navigation.yaml"
        ),
        str(SHIPPED.parent / "absent.yaml"),
    ],
)
def test_the_instrument_is_a_registry_id_never_a_path(instrument: str) -> None:
    """The refusal lists the shipped ids and says nothing of the server's files: the same words
    for a file that exists, one that is a valid instrument, and one that does not exist."""
    data = {**yaml.safe_load(SHIPPED.read_text()), "instrument": instrument}
    with pytest.raises(ProtocolFileError) as error:
        parse_protocol(data)
    assert error.value.field == "instrument"
    assert error.value.rule == (
        f"{instrument!r} is not a shipped instrument (known: {available_instruments()})"
    )
    assert "pirk2022-social-navigation" in available_instruments()


@pytest.mark.parametrize("instrument", ["navstudy-demographics", "navstudy-post-study"])
def test_a_form_that_is_not_a_rating_sheet_is_refused_as_the_per_trial_instrument(
    instrument: str,
) -> None:
    data = {**yaml.safe_load(SHIPPED.read_text()), "instrument": instrument}
    with pytest.raises(ProtocolFileError) as error:
        parse_protocol(data)
    assert error.value.field == "instrument"
    assert "not a per-trial rating instrument" in error.value.rule
