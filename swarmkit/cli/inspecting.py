"""`swarmkit info` and `swarmkit plugins`."""

from __future__ import annotations

import attrs
import click

from .base import clean_errors, main


@main.command()
@click.option("--kind", help="Only this component kind.")
@click.option("--markdown", is_flag=True, help="Print the scenario reference.")
@clean_errors
def plugins(kind, markdown):
    """List every registered component by kind, with its parameters."""
    from ..components import KINDS
    from ..params import describe_type, fields_of
    from ..plugins import build_registry, make_manager

    registry = build_registry(make_manager())
    if markdown:
        from ..reference import scenario_reference

        click.echo(scenario_reference(registry), nl=False)
        return
    tables = _tables_by_kind()
    if kind:
        # a scenario table name works too: sensors, actuators, evolution, ...
        aliases = {t.strip("[]"): k for k, names in tables.items() for t in names}
        kind = kind if kind in KINDS else aliases.get(kind.strip("[]"), kind)
        if kind not in KINDS:
            known = sorted({*KINDS, *aliases})
            raise click.ClickException(
                f"unknown kind {kind!r}; known: {', '.join(known)}"
            )
    current = None
    for k, name, entry in registry.items():
        if kind and k != kind:
            continue
        if k != current:
            where = ", ".join(tables.get(k, ())) or "inside another component"
            click.echo(f"\n{k} (scenario table: {where}): {KINDS[k]}")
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


def _tables_by_kind() -> dict[str, list[str]]:
    """Kind -> the scenario tables that choose a component of it."""
    from ..params import fields_of
    from ..scenario import Setup

    out: dict[str, list[str]] = {}
    for f in fields_of(Setup):
        kind = f.metadata.get("component")
        if kind:
            name = f"[[{f.name}]]" if f.metadata.get("many") else f"[{f.name}]"
            out.setdefault(kind, []).append(name)
    return out


def _show(value) -> str:
    from ..params import ComponentSpec

    if isinstance(value, ComponentSpec):
        return value.type
    if hasattr(value, "__attrs_attrs__"):
        return "{table}"
    return repr(value)


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@clean_errors
def info(run_file):
    """Print what RUN_FILE holds (for an unfinished run: its working file)."""
    from ..store import RunData

    data = RunData(run_file)
    a = data.attrs
    sf = data.swarm_fitness
    final = f"{sf[-1]:g}" if len(sf) else "n/a"
    rows = [
        ("run file", str(data.path)),
        ("scenario", a["scenario_name"]),
        ("status", _status_text(data)),
        ("seed", a["seed"]),
        ("steps", f"{a['steps_done']} of {a['steps']}"),
        ("robots", data.n_robots),
        ("generations", data.generations),
        ("final swarm fitness", final),
        ("genomes", data.genomes_born),
        ("swarmkit version", a["swarmkit_version"]),
        ("format version", a["format_version"]),
        ("created", a["created"]),
    ]
    if a.get("resumed_from"):
        rows.append(("resumed from", ", ".join(f"step {s}" for s in a["resumed_from"])))
    rows += _checkpoint_rows(data)
    for key, value in rows:
        click.echo(f"{key:<20} {value}")


def _status_text(data) -> str:
    a = data.attrs
    if data.status in ("running", "stale"):
        age = data.heartbeat_age()
        when = f"{a.get('heartbeat')} ({_ago(age)})" if age is not None else "unknown"
        who = f"pid {a.get('pid', '?')} on host {a.get('host') or '?'}"
        if data.status == "running":
            return f"running ({who}; last advanced {when})"
        return (
            f"stale: the process that wrote it ({who}) is gone; it last advanced "
            f"at {when}. Run the same command again to resume it"
        )
    return data.status + (f" ({a['error']})" if a.get("error") else "")


def _ago(seconds: float) -> str:
    seconds = max(0, int(seconds))
    if seconds < 120:
        return f"{seconds} s ago"
    if seconds < 7200:
        return f"{seconds // 60} min ago"
    return f"{seconds // 3600} h ago"


def _checkpoint_rows(data) -> list[tuple[str, str]]:
    from ..store import RunFiles
    from ..store.checkpoint import checkpoint_step

    if data.status == "complete":
        return []
    ckpt = RunFiles.of(data.path).checkpoint
    step = checkpoint_step(ckpt) if ckpt.exists() else None
    if step is None:
        return [("checkpoint", "none (a rerun starts from step 0)")]
    return [("checkpoint", f"step {step} in {ckpt} (a rerun resumes from there)")]
