"""The plugin contract: documented hooks, loud registries, blocking, the
third-party example plugin installed as a package."""

from __future__ import annotations

import importlib.metadata
import inspect
from pathlib import Path

import attrs
import numpy as np
import pytest

import swarmkit
from swarmkit import ScenarioError, hookspecs, testing
from swarmkit.params import fields_of
from swarmkit.plugins import build_registry, make_manager
from swarmkit.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
HOOKS = [
    name
    for name, fn in inspect.getmembers(hookspecs, inspect.isfunction)
    if name.startswith("swarmkit_")
]


@pytest.mark.parametrize("name", HOOKS)
def test_every_hook_is_documented(name):
    fn = getattr(hookspecs, name)
    doc = inspect.getdoc(fn) or ""
    assert doc and doc.splitlines()[0].endswith("."), f"{name}: one-line summary"
    for param in inspect.signature(fn).parameters:
        assert f":param {param}:" in doc, f"{name}: parameter {param} undocumented"
    assert "Fires" in doc or "Calling mode" in doc or "Called" in doc


def test_every_registered_component_and_parameter_is_documented(registry):
    for kind, name, entry in registry.items():
        assert entry.cls.describe(), f"{kind} {name}: no docstring"
        for f in fields_of(entry.cls.Params):
            assert f.metadata.get("help"), f"{kind} {name}: {f.name} has no help"


def test_builtins_come_from_the_entry_point_group():
    eps = importlib.metadata.entry_points(group="swarmkit.plugins")
    own = {ep.name for ep in eps if ep.dist and ep.dist.name == "swarmkit"}
    assert {"arena", "rays", "medea", "selection", "mutation"} <= own
    reg = build_registry(make_manager(autoload=False))
    assert reg.get("strategy", "two-phase-medea").plugin == "medea"


def test_a_name_two_plugins_register_asks_for_the_qualified_name():
    class Clash(swarmkit.Selection):
        """A second 'best'."""

        name = "best"

        def select(self, fitness):
            return int(np.argmin(fitness))

    class Plugin:
        @swarmkit.hookimpl
        def swarmkit_register_components(self):
            return [Clash]

    registry = testing.registry(Plugin())  # a clash does not stop swarmkit
    names = registry.names("selection")
    assert "best" not in names and "selection:best" in names
    own = "plugin:best"  # the object's class name, as testing.registry names it
    assert registry.get("selection", own).cls is Clash
    assert registry.get("selection", "selection:best").cls is not Clash
    assert registry.get("selection", "tournament").plugin == "selection"  # unique
    with pytest.raises(KeyError, match="provided by 2 plugins") as exc:
        registry.get("selection", "best")
    message = exc.value.args[0]
    assert "'plugin:best' (plugin plugin)" in message
    assert "'selection:best' (package swarmkit" in message
    data = testing.small_scenario()
    data["evolution"]["selection"] = {"type": "best"}
    with pytest.raises(ScenarioError, match="evolution.selection.type.*provided by 2"):
        load_scenario(data, registry=registry)
    data["evolution"]["selection"] = {"type": own}
    spec = load_scenario(data, registry=registry).setup.evolution.params.selection
    assert spec.type == own and spec.plugin == "plugin"


def test_misspelt_hook_fails_before_step_zero():
    class Typo:
        @swarmkit.hookimpl
        def swarmkit_run_strat(self, run):
            pass

    pm = make_manager(autoload=False)
    with pytest.raises(Exception, match="swarmkit_run_strat"):
        pm.register(Typo())
        pm.check_pending()


def test_blocking_a_plugin(small, monkeypatch):
    small["scenario"]["block"] = ["medea"]
    with pytest.raises(ScenarioError, match="unknown strategy type"):
        load_scenario(small)
    small["scenario"]["block"] = []
    monkeypatch.setenv("SWARMKIT_BLOCK_PLUGINS", "selection")
    with pytest.raises(ScenarioError, match="unknown selection type"):
        load_scenario(small)


def test_scenario_plugin_modules_are_imported(small):
    small["scenario"]["plugins"] = ["failing_plugin"]
    small["task"] = {"type": "failing-task"}
    assert load_scenario(small).setup.task.plugin == "failing_plugin"
    small["scenario"]["plugins"] = ["no_such_plugin_module"]
    with pytest.raises(ScenarioError, match="no_such_plugin_module"):
        load_scenario(small)


def test_params_are_frozen_attrs(registry):
    for _, _, entry in registry.items():
        assert attrs.has(entry.cls.Params)


# -- the example third-party plugin (installed by the README's test command) --

example = pytest.importorskip(
    "swarmkit_example_plugin",
    reason="install it: pip install -e examples/swarmkit-example-plugin",
)


def test_example_plugin_is_found_through_its_entry_point(monkeypatch, tmp_path):
    monkeypatch.delenv("SWARMKIT_DISABLE_PLUGIN_AUTOLOAD")
    reg = build_registry(make_manager())
    assert reg.get("selection", "rank").plugin == "example"
    assert reg.get("sensor", "light").distribution.startswith("swarmkit-example-plugin")
    path = swarmkit.run(
        ROOT / "examples" / "swarmkit-example-plugin" / "scenario.toml",
        out=tmp_path,
        steps=600,
    )
    run = swarmkit.load(path)
    assert run.status == "complete"
    assert run.scenario["evolution"]["selection"]["type"] == "rank"
    assert run.genome(0).shape == ((16 + 3 + 1 + 2) * 2,)  # the light adds 3 inputs


def test_example_plugin_is_not_loaded_when_autoload_is_off(small):
    small["evolution"]["selection"] = {"type": "rank"}
    with pytest.raises(ScenarioError, match="unknown selection type 'rank'"):
        load_scenario(small)


class _ForgetfulTask(swarmkit.Task):
    """Rewards every seventh step it counts, and wrongly calls its count transient."""

    name = "forgetful"
    transient = frozenset({"count"})

    def setup(self, world):
        self.n, self.count = world.n, 0

    def step(self, world, active):
        self.count += 1
        return np.full(self.n, float(self.count % 7 == 0))


class _ForgetfulPlugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [_ForgetfulTask]


def test_check_resume_catches_state_a_component_does_not_save(tmp_path):
    scenario = testing.small_scenario()
    scenario["task"] = {"type": "forgetful"}
    with pytest.raises(AssertionError, match="differs after a stop and resume"):
        testing.check_resume(
            scenario, tmp_path, registry=testing.registry(_ForgetfulPlugin())
        )


def test_example_rank_selection_probabilities():
    import numpy as np

    sel = example.RankSelection(
        example.RankParams(pressure=2.0), np.random.default_rng(0)
    )
    p = sel.probabilities(5)
    assert np.isclose(p.sum(), 1) and p[0] == 0 and np.all(np.diff(p) > 0)
    fitness = np.array([5.0, 1.0, 3.0, 4.0, 2.0])
    counts = np.bincount([sel.select(fitness) for _ in range(5000)], minlength=5)
    assert counts[1] == 0 and counts[0] > counts[3] > counts[2] > counts[4]


def test_everything_a_run_needs_pickles(registry, small):
    # process pools and Dask workers ship scenarios and parameters by pickle
    import pickle

    sc = load_scenario(small, registry=registry)
    assert pickle.loads(pickle.dumps(sc.setup)) == sc.setup
    for _, _, entry in registry.items():
        params = (
            entry.cls.Params()
            if not fields_of(entry.cls.Params)
            or all(f.default is not attrs.NOTHING for f in fields_of(entry.cls.Params))
            else None
        )
        if params is not None:
            assert pickle.loads(pickle.dumps(params)) == params


def test_an_observer_method_without_hookimpl_is_named_in_a_warning(tmp_path):
    from swarmkit.plugins import PluginWarning

    class Forgetful:
        def swarmkit_run_start(self, run):  # no @hookimpl: never called
            raise AssertionError("called")

        def swarmkit_on_birth(self, run):  # not a hook at all
            pass

        @swarmkit.hookimpl
        def swarmkit_run_end(self, run, status, error):
            self.ended = status

    obs = Forgetful()
    with pytest.warns(PluginWarning) as caught:
        swarmkit.run(testing.small_scenario(scenario__steps=20), out=tmp_path,
                     observers=[obs])  # fmt: skip
    text = " ".join(str(w.message) for w in caught)
    assert "Forgetful: method swarmkit_run_start is not marked" in text
    assert "swarmkit_on_birth is not a swarmkit hook" in text
    assert obs.ended == "complete"
