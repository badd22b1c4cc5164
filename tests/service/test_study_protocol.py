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


def _phased(**fields: object) -> dict:
    data = {k: v for k, v in yaml.safe_load(SHIPPED.read_text()).items() if k != "instrument"}
    return {**data, "per_trial": ["rosas"], **fields}


def test_phases_and_languages_are_read_and_the_old_instrument_means_per_trial() -> None:
    protocol = parse_protocol(
        _phased(
            languages=["de", "en"],
            pre_study=["navstudy-demographics"],
            per_trial=["rosas", "godspeed"],
            post_study=["navstudy-post-study"],
        )
    )
    assert protocol.phases == {
        "pre_study": ["navstudy-demographics"],
        "per_trial": ["rosas", "godspeed"],
        "post_study": ["navstudy-post-study"],
    }
    assert protocol.languages == ["de", "en"]
    shipped = load_protocol(SHIPPED)
    assert shipped.phases["per_trial"] == ["pirk2022-social-navigation"]
    assert shipped.languages == ["en"]


@pytest.mark.parametrize(
    ("fields", "field", "rule"),
    [
        ({"per_trial": []}, "per_trial", "is required"),
        ({"instrument": "rosas"}, "per_trial", "either instrument (the older form) or per_trial"),
        ({"per_trial": ["navstudy-post-study"]}, "per_trial[0]", "not a per-trial rating"),
        ({"per_trial": ["rosas", "rosas"]}, "per_trial[1]", "repeats instrument 'rosas'"),
        ({"pre_study": ["nope"]}, "pre_study[0]", "'nope' is not a shipped instrument"),
        ({"post_study": ["../rosas"]}, "post_study[0]", "is not a shipped instrument"),
        ({"languages": ["fr"]}, "per_trial[0]", "every instrument must provide every offered"),
        ({"languages": ["en", "en"]}, "languages[1]", "repeats language 'en'"),
        ({"languages": []}, "languages", "at least 1"),
        ({"pre_study": ["rosas"] * 9}, "pre_study", "at most 8"),
    ],
)
def test_phase_refusals_name_the_field_and_the_rule(fields: dict, field: str, rule: str) -> None:
    with pytest.raises(ProtocolFileError) as error:
        parse_protocol(_phased(**fields))
    assert error.value.field == field
    assert rule in error.value.rule


def test_the_old_instrument_field_is_refused_in_a_language_it_lacks() -> None:
    data = {**yaml.safe_load(SHIPPED.read_text()), "languages": ["en", "fr"]}
    with pytest.raises(ProtocolFileError) as error:
        parse_protocol(data)
    assert error.value.field == "instrument"
    assert "has no texts in ['fr']" in error.value.rule
    german = parse_protocol({**data, "languages": ["en", "de"]})  # its translation file
    assert german.languages == ["en", "de"]
