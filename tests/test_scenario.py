"""Scenario loading: validation, errors with file and key, overrides, sweeps."""

from __future__ import annotations

import tomllib

import pytest
import tomli_w
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit import ScenarioError, testing
from swarmkit.scenario import load_scenario, parse_override


def write(tmp_path, data, name="s.toml"):
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data) if isinstance(data, dict) else data)
    return path


def error(scenario, overrides=None) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(scenario, overrides)
    return str(info.value)


def test_defaults_are_filled_in_and_dumped(small):
    sc = load_scenario(small)
    resolved = sc.to_dict()
    assert resolved["evolution"]["selection"] == {
        "type": "tournament",
        "pressure": 1.0,
        "rounding": "floor",
    }
    assert resolved["evolution"]["variation"]["bounds"] == [-5.0, 5.0]
    assert resolved["communication"] == {"type": "ray-contact"}
    assert resolved["world"]["items"]["footprint"] == 12.0
    again = load_scenario(tomllib.loads(sc.to_toml()))
    assert again.to_toml() == sc.to_toml()


def test_toml_syntax_error_names_line_and_column(tmp_path):
    path = write(tmp_path, "[scenario]\nname = \n")
    msg = error(path)
    assert str(path) in msg and "line 2" in msg and "column" in msg


def test_missing_file(tmp_path):
    assert "no such scenario file" in error(tmp_path / "nope.toml")


def test_unknown_component_type_lists_known_and_closest(small):
    small["evolution"]["type"] = "two-phase-meda"
    msg = error(small)
    assert "evolution.type" in msg and "two-phase-medea" in msg
    assert "Did you mean 'two-phase-medea'" in msg and "vanilla-ee" in msg


def test_unknown_key_suggests_the_closest(tmp_path, small):
    small["evolution"]["selection"] = {"type": "tournament", "presure": 0.5}
    path = write(tmp_path, small)
    msg = error(path)
    assert msg.startswith(f"{path}: evolution.selection.presure: is not a known key")
    assert "Did you mean 'pressure'" in msg


def test_wrong_type_and_out_of_range(small):
    small["robot"]["count"] = "many"
    assert "robot.count: must be integer; got 'many'" in error(small)
    small["robot"]["count"] = 0
    assert "robot.count: must be a number >= 1; got 0" in error(small)
    small["robot"]["count"] = 8
    small["sensors"][1]["encoding"] = "proximty"
    msg = error(small)
    assert "sensors[1].encoding" in msg and "Did you mean 'proximity'" in msg


def test_unknown_top_level_table(small):
    small["evolutoin"] = {}
    assert (
        "evolutoin: is not a known top-level table. Did you mean 'evolution'"
        in error(small)
    )


def test_overrides_set_nested_values_and_components(small):
    sc = load_scenario(
        small,
        [
            "evolution.selection.pressure=0.25",
            "scenario.steps=77",
            "world.items.count=3",
        ],
    )
    assert sc.setup.evolution.params.selection.params.pressure == 0.25
    assert sc.meta.steps == 77 and sc.setup.world.params.items.count == 3
    sc = load_scenario(small, {"evolution.selection.type": "best"})
    assert sc.setup.evolution.params.selection.type == "best"
    assert "evolution.selection.presure" in error(
        small, ["evolution.selection.presure=0.5"]
    )


def test_override_parsing():
    assert parse_override("a.b=0.5") == ("a.b", 0.5)
    assert parse_override("a = [1, 2]") == ("a", [1, 2])
    assert parse_override("name=hello") == ("name", "hello")
    with pytest.raises(ScenarioError, match="key=value"):
        parse_override("nonsense")


def test_sweep_axes_are_validated(small):
    small["sweep"] = {"evolution.selection.pressure": [0.0, 0.5, 1.0]}
    assert load_scenario(small).sweep == {
        "evolution.selection.pressure": (0.0, 0.5, 1.0)
    }
    small["sweep"] = {"evolution.selection.pressure": [0.0, 1.5]}
    msg = error(small)
    assert "sweep.evolution.selection.pressure" in msg and "1.5" in msg
    small["sweep"] = {"evolution.selection.pressure": []}
    assert "non-empty array" in error(small)
    # two runs of one condition would race for one file
    small["sweep"] = {"evolution.selection.pressure": [0.5, 1.0, 0.5]}
    msg = error(small)
    assert "sweep.evolution.selection.pressure" in msg and "0.5 twice" in msg
    small["sweep"] = {"evolution.selection.pressure": [0, 0.0]}  # int, float
    assert load_scenario(small).sweep["evolution.selection.pressure"] == (0, 0.0)


def test_missing_type_uses_the_default_component(small):
    small["evolution"].pop("type")
    assert load_scenario(small).setup.evolution.type == "two-phase-medea"


@settings(max_examples=60, deadline=None)
@given(
    count=st.integers(1, 90),  # the small arena holds about 95 robots
    pressure=st.floats(0, 1, allow_nan=False),
    sigma=st.floats(0, 10, allow_nan=False),
    steps=st.integers(1, 10**7),
    encoding=st.sampled_from(["proximity", "distance"]),
)
def test_valid_values_round_trip_through_the_resolved_toml(
    count, pressure, sigma, steps, encoding
):
    data = testing.small_scenario()
    data["robot"]["count"] = count
    data["scenario"]["steps"] = steps
    data["evolution"]["selection"] = {"type": "tournament", "pressure": pressure}
    data["evolution"]["variation"] = {"type": "gaussian", "sigma": sigma}
    data["sensors"][0]["encoding"] = encoding
    sc = load_scenario(data)
    back = tomllib.loads(sc.to_toml())
    assert back["robot"]["count"] == count and back["scenario"]["steps"] == steps
    assert back["evolution"]["selection"]["pressure"] == pressure
    assert back["evolution"]["variation"]["sigma"] == sigma
    assert back["sensors"][0]["encoding"] == encoding
    assert load_scenario(back).to_toml() == sc.to_toml()


@settings(max_examples=60, deadline=None)
@given(
    st.one_of(
        st.text(max_size=5),
        st.lists(st.integers(), max_size=3),
        st.none(),
        st.floats(allow_nan=True),
    )
)
def test_any_wrong_value_gives_a_scenario_error_not_a_crash(value):
    data = testing.small_scenario()
    data["evolution"]["evaluation_steps"] = value
    if isinstance(value, float) and value.is_integer() and value >= 1:
        return  # 3.0 is accepted as 3
    with pytest.raises(ScenarioError, match="evolution.evaluation_steps"):
        load_scenario(data)


def test_changing_a_component_type_drops_the_old_types_parameters():
    from swarmkit.scenario import set_dotted

    data = {"evolution": {"marker": {"type": "gene-clocks", "update": False}}}
    set_dotted(data, "evolution.marker.type", "timestamps", "t")
    assert data == {"evolution": {"marker": {"type": "timestamps"}}}
    set_dotted(data, "evolution.marker.type", "timestamps", "t")  # same type: kept
    data["evolution"]["marker"]["x"] = 1
    set_dotted(data, "evolution.marker.type", "timestamps", "t")
    assert data["evolution"]["marker"] == {"type": "timestamps", "x": 1}
