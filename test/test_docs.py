"""Documentation that is generated or that quotes the code must match it."""

from pathlib import Path

from wmr_slip_control.params.doc import render
from wmr_slip_control.params.schemas import SCHEMAS

REPO = Path(__file__).resolve().parents[1]


def test_the_parameter_reference_is_up_to_date():
    committed = (REPO / "docs" / "parameters.md").read_text()
    assert committed == render(), "run: python -m wmr_slip_control.params.doc > docs/parameters.md"


def test_every_parameter_has_a_sentence_of_description():
    for schema in SCHEMAS.values():
        for spec in schema.params:
            assert spec.description.endswith("."), f"{schema.node}.{spec.name}"


def test_the_readme_lists_every_topic_of_the_contract():
    readme = (REPO / "README.md").read_text()
    for topic in ("/reference", "/reference/path", "/odom", "/joint_states", "/slip_estimate", "/wheel_cmd",
                  "/tracker/error", "/tracker/cmd_twist", "/sim/slip_truth", "/clock", "/sim/done"):
        assert f"`{topic}`" in readme, topic
