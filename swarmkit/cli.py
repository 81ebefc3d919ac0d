"""The `swarmkit` command: run, validate, plugins, info.

Domain errors (`SwarmkitError`) become one-paragraph messages and a
non-zero exit here, and only here; the library raises them.
"""

from __future__ import annotations

import functools
import sys

import attrs
import click

from .errors import RunInterrupted, SwarmkitError


def _clean_errors(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except RunInterrupted as exc:
            click.echo(f"swarmkit: {exc}", err=True)
            sys.exit(130)
        except SwarmkitError as exc:
            raise click.ClickException(str(exc)) from None

    return wrapper


@click.group()
@click.version_option(package_name="swarmkit")
def main():
    """Distributed embodied evolution of robot swarms."""


@main.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Output folder (default: runs/<scenario name>).",
)
@click.option("--seed", type=int, help="Root seed (default: scenario.seed).")
@click.option("--steps", type=click.IntRange(min=1), help="Run length in steps.")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario value, e.g. evolution.selection.pressure=0.5."
    " Repeatable.",
)
@click.option("--overwrite", is_flag=True, help="Replace a different run in the way.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_clean_errors
def run(scenario, out, seed, steps, overrides, overwrite, quiet):
    """Run SCENARIO once; write its HDF5 run file and print a summary."""
    from .runner import execute, prepare_scenario
    from .store import RunData

    sc = prepare_scenario(scenario, seed=seed, steps=steps, overrides=list(overrides))
    fixed = {o.split("=", 1)[0].strip() for o in overrides}
    unfixed = [axis for axis in sc.sweep if axis not in fixed]
    if unfixed:
        axes = ", ".join(unfixed)
        click.echo(
            f"note: single run with the base values of the sweep axes ({axes}); "
            f"fix an axis with --set KEY=VALUE.",
            err=True,
        )
    result = execute(sc, out=out, overwrite=overwrite, progress=not quiet)
    data = RunData(result.path)
    if result.reused:
        click.echo(
            f"{result.path} already holds this run (same scenario and seed, "
            f"complete); kept it. Use --overwrite to run it again."
        )
    click.echo(summary_text(data))


def summary_text(data) -> str:
    """The short end-of-run summary printed by `swarmkit run`."""
    sf = data.swarm_fitness
    lines = [
        f"scenario        {data.attrs['scenario_name']} (seed {data.attrs['seed']}, "
        f"{data.n_robots} robots)",
        f"status          {data.status}",
        f"steps           {data.attrs['steps_done']} of {data.attrs['steps']}",
        f"generations     {len(sf)} completed by every robot",
    ]
    if len(sf):
        lines.append(f"swarm fitness   first {sf[0]:g}, last {sf[-1]:g} (eq. 5.1)")
    for key, value in data.summary.items():
        lines.append(f"{key:<15} {value:g}")
    lines += [
        f"genomes born    {data.genomes_born}",
        f"wall time       {data.attrs['wall_time_s']:.1f} s",
        f"run file        {data.path}",
    ]
    return "\n".join(lines)


@main.command()
@click.argument("scenario", type=click.Path(dir_okay=False))
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE")
@_clean_errors
def validate(scenario, overrides):
    """Check SCENARIO (and overrides) without running it."""
    from .scenario import load_scenario

    sc = load_scenario(scenario, list(overrides))
    n = sc.setup.robot.params.count
    sweep = f", sweep over {', '.join(sc.sweep)}" if sc.sweep else ""
    click.echo(
        f"{scenario}: valid ({sc.meta.name}: {n} robots, {sc.meta.steps} steps{sweep})"
    )


@main.command()
@click.option("--kind", help="Only this component kind.")
@click.option("--markdown", is_flag=True, help="Print the scenario reference.")
@_clean_errors
def plugins(kind, markdown):
    """List every registered component by kind, with its parameters."""
    from .components import KINDS
    from .params import describe_type, fields_of
    from .plugins import build_registry, make_manager

    registry = build_registry(make_manager())
    if markdown:
        from .reference import scenario_reference

        click.echo(scenario_reference(registry), nl=False)
        return
    if kind and kind not in KINDS:
        raise click.ClickException(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
    current = None
    for k, name, entry in registry.items():
        if kind and k != kind:
            continue
        if k != current:
            click.echo(f"\n{k}: {KINDS[k]}")
            current = k
        source = entry.plugin + (
            f", {entry.distribution}" if entry.distribution else ""
        )
        click.echo(f"  {name}  [plugin {source}]  {entry.cls.describe()}")
        for f in fields_of(entry.cls.Params):
            default = "required" if f.default is attrs.NOTHING else _show(f.default)
            unit = f" [{f.metadata['unit']}]" if f.metadata.get("unit") else ""
            click.echo(
                f"      {f.name}: {describe_type(f.type)} = {default}{unit}  "
                f"{f.metadata.get('help', '')}"
            )


def _show(value) -> str:
    from .params import ComponentSpec

    if isinstance(value, ComponentSpec):
        return value.type
    if hasattr(value, "__attrs_attrs__"):
        return "{table}"
    return repr(value)


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@_clean_errors
def info(run_file):
    """Print what RUN_FILE holds."""
    from .store import RunData

    data = RunData(run_file)
    a = data.attrs
    sf = data.swarm_fitness
    final = f"{sf[-1]:g}" if len(sf) else "n/a"
    rows = [
        ("run file", str(data.path)),
        ("scenario", a["scenario_name"]),
        ("status", data.status + (f" ({a['error']})" if a.get("error") else "")),
        ("seed", a["seed"]),
        ("steps", f"{a['steps_done']} of {a['steps']}"),
        ("robots", data.n_robots),
        ("generations", len(sf)),
        ("final swarm fitness", final),
        ("genomes", data.genomes_born),
        ("swarmkit version", a["swarmkit_version"]),
        ("format version", a["format_version"]),
        ("created", a["created"]),
    ]
    for key, value in rows:
        click.echo(f"{key:<20} {value}")


if __name__ == "__main__":  # pragma: no cover
    main()
