"""The plugin manager and the component registry.

Load order (documented in the plugin guide):

1. every entry point in the group `swarmkit.plugins` — swarmkit's built-in
   mechanisms are registered there exactly as a third-party package's are;
   with `SWARMKIT_DISABLE_PLUGIN_AUTOLOAD=1` only swarmkit's own entry
   points load;
2. modules a scenario names in `scenario.plugins` (imported by name);
3. plugins named in `scenario.block` or `SWARMKIT_BLOCK_PLUGINS`
   (comma-separated) are blocked and never register.

One manager is built per run or CLI invocation; there is no global one.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
from collections.abc import Iterable

import attrs
import pluggy

from . import hookspecs, numba_cache
from .components import BASES, KINDS, Component
from .errors import PluginError, closest

ENTRY_POINT_GROUP = "swarmkit.plugins"
#: The marker of every hook implementation: `@swarmkit.hookimpl` on a plugin
#: module's `swarmkit_register_components` and on an observer's methods.
hookimpl = pluggy.HookimplMarker("swarmkit")


class PluginWarning(UserWarning):
    """Something in a plugin that swarmkit can run but probably not as meant."""


def register_observer(pm: pluggy.PluginManager, observer) -> None:
    """Register `observer`'s hooks, warning about methods that look like
    hooks but would never be called (no `@hookimpl`, or no such hook)."""
    import warnings

    hooks = {name for name in dir(pm.hook) if name.startswith("swarmkit_")}
    cls = type(observer)
    for name in dir(cls):
        if not name.startswith("swarmkit_"):
            continue
        fn = getattr(cls, name)
        if not callable(fn) or hasattr(fn, "swarmkit_impl"):
            continue
        why = (
            "is not marked @swarmkit.hookimpl"
            if name in hooks
            else "is not a swarmkit hook (see swarmkit.hookspecs)"
        )
        warnings.warn(
            f"observer {cls.__module__}.{cls.__qualname__}: method {name} {why}, "
            f"so swarmkit never calls it.",
            PluginWarning,
            stacklevel=3,
        )
    pm.register(observer)


@attrs.frozen
class Registered:
    """One registered component class and the plugin that provided it."""

    cls: type
    plugin: str
    distribution: str = ""  # "name version" of the package that provided it

    def source(self) -> str:
        """Where it comes from, for messages: the package, or the plugin."""
        return (
            f"package {self.distribution}"
            if self.distribution
            else (f"plugin {self.plugin}")
        )


class Registry:
    """Component classes by kind and name; unknown names fail loudly.

    Every component has a qualified name, `plugin:name` (the plugin's entry
    point or module name, then the component's `name`). The short name
    works wherever it is unique among the installed plugins; when two
    plugins register the same name, both are kept and the short name asks
    for the qualified one (a clash never stops swarmkit).
    """

    def __init__(self, pm: pluggy.PluginManager | None = None) -> None:
        self._by_kind: dict[str, dict[str, Registered]] = {k: {} for k in KINDS}
        self._short: dict[str, dict[str, list[str]]] = {k: {} for k in KINDS}
        #: the plugin manager the components came from; runs fire events on it
        self.pm = pm

    def add(self, cls: type, plugin: str, distribution: str = "") -> None:
        """Register `cls` (from `plugin`) as `plugin:name`."""
        kind, name = getattr(cls, "kind", ""), getattr(cls, "name", "")
        if kind not in KINDS:
            raise PluginError(
                f"plugin '{plugin}' registers {cls.__qualname__} with unknown "
                f"kind {kind!r}; known kinds: {', '.join(KINDS)}."
            )
        if not name or ":" in name:
            raise PluginError(
                f"plugin '{plugin}' registers {cls.__qualname__} "
                + ("without a name." if not name else f"as {name!r}: no ':' in names.")
            )
        base = BASES[kind]
        if not (isinstance(cls, type) and issubclass(cls, Component)):
            raise PluginError(
                f"plugin '{plugin}' registers {cls!r} as a {kind}, but it is not "
                f"a subclass of swarmkit.components.{base.__name__}."
            )
        if not attrs.has(cls.Params):
            raise PluginError(
                f"plugin '{plugin}': {kind} '{name}' has a Params that is not an "
                f"attrs class."
            )
        qualified = f"{plugin}:{name}"
        if qualified in self._by_kind[kind]:
            raise PluginError(
                f"plugin '{plugin}' registers two {kind} components named '{name}'."
            )
        self._by_kind[kind][qualified] = Registered(cls, plugin, distribution)
        self._short[kind].setdefault(name, []).append(qualified)

    def qualified(self, kind: str, name: str) -> str:
        """The qualified name `name` stands for; KeyError (with a hint, or the
        qualified names to choose from) when there is none or several."""
        if name in self._by_kind[kind]:
            return name
        choices = self._short[kind].get(name, [])
        if len(choices) == 1:
            return choices[0]
        if choices:
            listed = "; ".join(
                f"'{q}' ({self._by_kind[kind][q].source()})" for q in sorted(choices)
            )
            raise KeyError(
                f"{kind} type {name!r} is provided by {len(choices)} plugins: "
                f'{listed}. Name the one you mean, e.g. type = "{sorted(choices)[0]}".'
            )
        known = self.names(kind)
        raise KeyError(
            f"unknown {kind} type {name!r}; known {kind} types: "
            f"{', '.join(known) or '(none)'}.{closest(name, known)}"
        )

    def get(self, kind: str, name: str) -> Registered:
        """The component `name` (short or qualified) of `kind`; raises
        KeyError with a hint."""
        return self._by_kind[kind][self.qualified(kind, name)]

    def names(self, kind: str) -> list[str]:
        """Registered names of one kind, sorted: the short name where it is
        unique, the qualified names where plugins clash."""
        out = []
        for name, choices in self._short[kind].items():
            out.extend([name] if len(choices) == 1 else choices)
        return sorted(out)

    def items(self) -> Iterable[tuple[str, str, Registered]]:
        """Every (kind, name, registered) triple, by kind then name."""
        for kind in KINDS:
            for name in self.names(kind):
                yield kind, name, self.get(kind, name)


def _env_list(var: str) -> list[str]:
    return [s.strip() for s in os.environ.get(var, "").split(",") if s.strip()]


def make_manager(
    modules: Iterable[str] = (), block: Iterable[str] = (), autoload: bool | None = None
) -> pluggy.PluginManager:
    """Build a fresh plugin manager: entry points, then `modules`.

    :param modules: importable module names to register (scenario.plugins).
    :param block: plugin names (entry point names or module names) to block.
    :param autoload: load third-party entry points; default: unless
        SWARMKIT_DISABLE_PLUGIN_AUTOLOAD is set.
    """
    pm = pluggy.PluginManager("swarmkit")
    pm.add_hookspecs(hookspecs)
    distributions: dict[str, str] = {}
    pm.swarmkit_distributions = distributions  # plugin name -> "package version"
    for name in [*block, *_env_list("SWARMKIT_BLOCK_PLUGINS")]:
        pm.set_blocked(name)
    if autoload is None:
        autoload = not os.environ.get("SWARMKIT_DISABLE_PLUGIN_AUTOLOAD")
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        own = ep.dist is not None and ep.dist.name == "swarmkit"
        if not (own or autoload) or pm.is_blocked(ep.name):
            continue
        if pm.get_plugin(ep.name) is not None:
            continue
        numba_cache.refresh_module(ep.module)
        try:
            plugin = ep.load()
        except Exception as exc:
            dist = ep.dist.name if ep.dist else "?"
            raise PluginError(
                f"plugin '{ep.name}' (entry point {ep.value} of package {dist}) "
                f"failed to import: {exc}. Fix or uninstall it, or block it "
                f"with SWARMKIT_BLOCK_PLUGINS={ep.name}."
            ) from None
        pm.register(plugin, name=ep.name)
        if ep.dist is not None:
            distributions[ep.name] = f"{ep.dist.name} {ep.dist.version}"
    for module in modules:
        if pm.is_blocked(module) or pm.get_plugin(module) is not None:
            continue
        numba_cache.refresh_module(module)
        try:
            plugin = importlib.import_module(module)
        except Exception as exc:
            raise PluginError(
                f"plugin module '{module}' (scenario.plugins) could not be "
                f"imported: {exc}."
            ) from None
        if pm.is_registered(plugin):
            continue  # an installed plugin, already loaded from its entry point
        pm.register(plugin, name=module)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"a plugin implements an unknown hook: {exc}") from None
    return pm


def build_registry(pm: pluggy.PluginManager) -> Registry:
    """Collect every registered component class from `pm`."""
    registry = Registry(pm)
    distributions = getattr(pm, "swarmkit_distributions", {})
    for impl in pm.hook.swarmkit_register_components.get_hookimpls():
        name = pm.get_name(impl.plugin) or str(impl.plugin)
        try:
            classes = impl.function()
        except Exception as exc:
            raise PluginError(
                f"plugin '{name}' raised in swarmkit_register_components: {exc}"
            ) from None
        for cls in classes or ():
            registry.add(cls, name, distributions.get(name, ""))
    return registry
