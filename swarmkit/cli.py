"""The `swarmkit` command: run, validate, plugins, info.

Domain errors (`SwarmkitError`) become one-paragraph messages and a
non-zero exit here, and only here; the library raises them.
"""

from __future__ import annotations

import functools
import sys

import attrs
import click
import numpy as np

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
@click.option("--quiet", is_flag=True, help="No progress display.")
@click.option(
    "--replicates",
    type=click.IntRange(min=1),
    help="Replicates per condition (default: scenario.replicates).",
)
@click.option(
    "--axis",
    "axes",
    multiple=True,
    metavar="KEY=V1,V2",
    help="Run only these values of a sweep axis. Repeatable.",
)
@click.option(
    "--jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Runs at a time (local processes, or local Dask workers).",
)
@click.option(
    "--executor",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Where the runs of an experiment execute.",
)
@click.option(
    "--scheduler",
    metavar="ADDR",
    help="Dask scheduler, tcp://HOST:PORT (default: a local cluster).",
)
@_clean_errors
def run(
    scenario,
    out,
    seed,
    steps,
    overrides,
    overwrite,
    quiet,
    replicates,
    axes,
    jobs,
    executor,
    scheduler,
):
    """Run SCENARIO: one run, or every sweep condition x replicate.

    A scenario with open sweep axes, or more than one replicate, is an
    experiment: all its runs go into one folder (--out), with an index;
    running it again keeps finished runs and redoes the others.
    """
    from .experiment import is_experiment
    from .runner import execute, prepare_scenario
    from .store import RunData

    sc = prepare_scenario(scenario, seed=seed, steps=steps, overrides=list(overrides))
    fixed = [o.split("=", 1)[0].strip() for o in overrides]
    narrowed = dict(_parse_axis(a) for a in axes)
    multi = replicates is not None and replicates > 1
    if multi or narrowed or is_experiment(sc, fixed):
        _run_experiment(
            sc,
            out,
            fixed,
            narrowed,
            replicates,
            jobs,
            executor,
            scheduler,
            overwrite,
            quiet,
        )
        return
    if executor == "dask" or scheduler:
        click.echo(
            "note: a single run executes here; --executor applies to experiments.",
            err=True,
        )
    result = execute(
        sc,
        out=out,
        overwrite=overwrite,
        progress=not quiet,
        notify=lambda text: click.echo(text, err=True),
    )
    data = RunData(result.path)
    if result.reused:
        click.echo(
            f"{result.path} already holds this run (same scenario and seed, "
            f"complete); kept it. Use --overwrite to run it again."
        )
    click.echo(summary_text(data))


def _parse_axis(text: str) -> tuple[str, list]:
    import tomllib

    from .errors import ScenarioError

    if "=" not in text:
        raise ScenarioError("--axis", text, "must have the form KEY=V1,V2,...")
    key, raw = (t.strip() for t in text.split("=", 1))
    try:
        values = tomllib.loads(f"v = [{raw}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [v.strip() for v in raw.split(",")]
    return key, values


def _run_experiment(
    sc, out, fixed, axes, replicates, jobs, executor, scheduler, overwrite, quiet
):
    from .experiment import eta_text, run_experiment

    tty = sys.stderr.isatty()

    def progress(p):
        if quiet:
            return
        text = (
            f"runs {p['done']}/{p['total']} done, {p['running']} running, "
            f"{p['failed']} failed, ETA {eta_text(p['eta_s'])}"
        )
        click.echo(("\r" + text + " " * 8) if tty else text, err=True, nl=not tty)

    try:
        result = run_experiment(
            sc,
            out=out,
            fixed=fixed,
            axes=axes,
            replicates=replicates,
            executor=executor,
            jobs=jobs,
            scheduler=scheduler,
            overwrite=overwrite,
            progress=progress,
        )
    except KeyboardInterrupt:
        click.echo(
            "\nswarmkit: interrupted; complete runs are kept, interrupted ones are "
            "closed and readable. Run the same command again to finish.",
            err=True,
        )
        sys.exit(130)
    if tty and not quiet:
        click.echo("", err=True)
    click.echo(experiment_text(result))
    if result.failed:
        lines = [f"  {file}: {error}" for file, error in result.errors]
        others = result.total - result.failed
        went_on = f"the other {others} went on" if others else "no run of it completed"
        raise click.ClickException(
            f"{result.failed} of {result.total} runs failed; {went_on}:\n"
            + "\n".join(lines)
        )


def experiment_text(result) -> str:
    """The end-of-experiment lines printed by `swarmkit run`."""
    parts = [f"{result.completed} completed now"]
    if result.skipped:
        parts.append(f"{result.skipped} skipped (already complete)")
    parts += [f"{result.failed} failed", f"{result.interrupted} interrupted"]
    notes = []
    if result.resumed:
        notes.append(f"{result.resumed} resumed from a checkpoint")
    if result.retried:
        notes.append(f"{result.retried} retried after losing their worker")
    not_run = result.total - result.complete - result.failed - result.interrupted
    if not_run:
        notes.append(f"{not_run} not started")
    return "\n".join(
        [
            f"experiment {result.folder}: {result.total} runs, {result.complete} "
            f"complete ({', '.join(parts)})"
            + (f"; {', '.join(notes)}" if notes else ""),
            f"index {result.folder / 'index.csv'}; report with: swarmkit report "
            f"{result.folder}",
        ]
    )


def summary_text(data) -> str:
    """The short end-of-run summary printed by `swarmkit run`."""
    sf = data.swarm_fitness
    lines = [
        f"scenario        {data.attrs['scenario_name']} (seed {data.attrs['seed']}, "
        f"{data.n_robots} robots)",
        f"status          {data.status}",
        f"steps           {data.attrs['steps_done']} of {data.attrs['steps']}",
        f"generations     {data.generations} completed by every robot",
    ]
    if len(sf):
        how = (
            "mean over robots, eq. 7.4, per sample"
            if data.fitness_is_sampled
            else "eq. 5.1, per generation"
        )
        lines.append(f"swarm fitness   first {sf[0]:g}, last {sf[-1]:g} ({how})")
    for key, value in data.summary.items():
        lines.append(f"{key:<15} {value:g}")
    lines += [
        f"genomes born    {data.genomes_born}",
        f"wall time       {data.attrs['wall_time_s']:.1f} s",
    ]
    if data.attrs.get("resumed_from"):
        steps = ", ".join(str(s) for s in data.attrs["resumed_from"])
        lines.append(f"resumed from    step {steps} (checkpoints)")
    lines.append(f"run file        {data.path}")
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
@click.argument("experiment", type=click.Path(file_okay=False))
@click.option(
    "--budget",
    type=click.FloatRange(0, 1, min_open=True, max_open=True),
    default=0.9,
    show_default=True,
    help="Fraction of the generations before the final window (f_c, f_b).",
)
@click.option(
    "--target",
    "target_frac",
    default=0.75,
    show_default=True,
    type=click.FloatRange(0, 1, min_open=True),
    help="Target as a fraction of the maximum over all runs (g_f, f_a).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Where to write CSV and figures (default: EXPERIMENT/report).",
)
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@_clean_errors
def report(experiment, budget, target_frac, out, no_plots):
    """Online measures, statistics and figures of an EXPERIMENT folder."""
    from .report import write_report

    text, _ = write_report(
        experiment,
        budget=budget,
        target_frac=target_frac,
        out=out,
        plots=False if no_plots else None,
    )
    click.echo(text)


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option(
    "--lineage",
    "lineage_of",
    type=int,
    metavar="GENOME_ID",
    help="Print the ancestry of this genome.",
)
@click.option(
    "--best",
    is_flag=True,
    help="Print the ancestry of the best genome of the last generation (with "
    "lifetimes that differ per robot, as odNEAT's: the best of each robot's "
    "latest evaluation).",
)
@click.option(
    "--export",
    "export_to",
    type=click.Path(dir_okay=False),
    help="Write the graph: FILE.graphml, FILE.gexf or FILE.json.",
)
@click.option(
    "--survivors",
    is_flag=True,
    help="With --export or --plot: only the final population's ancestry.",
)
@click.option(
    "--plot",
    "plot_to",
    type=click.Path(dir_okay=False),
    help="Draw the tree (needs the plot extra), e.g. tree.png.",
)
@_clean_errors
def phylogeny(run_file, lineage_of, best, export_to, survivors, plot_to):
    """Summarise, trace, export or draw the phylogeny of RUN_FILE."""
    from . import lineage as lin
    from .store import RunData

    data = RunData(run_file)
    graph = data.phylogeny()
    final = [int(g) for g in data.final_genomes if int(g) in graph]
    if lineage_of is None and not best and not export_to and not plot_to:
        click.echo(_phylogeny_summary(data, graph, final))
        return
    if best:
        lineage_of = _best_genome(data)
    if lineage_of is not None:
        if lineage_of not in graph:
            raise click.ClickException(f"{run_file}: no genome with id {lineage_of}")
        click.echo(_lineage_text(graph, lineage_of))
    part = lin.prune_to(graph, final) if survivors else graph
    if export_to:
        try:
            lin.export(part, export_to)
        except (ValueError, OSError) as exc:
            raise click.ClickException(str(exc)) from None
        click.echo(
            f"wrote {export_to} ({part.number_of_nodes()} genomes, "
            f"{part.number_of_edges()} edges)"
        )
    if plot_to:
        try:
            lin.plot_tree(
                part,
                plot_to,
                title=f"{data.path.name}"
                + (" (ancestry of the final population)" if survivors else ""),
            )
        except ImportError:
            raise click.ClickException(
                "--plot needs the plot extra: pip install 'swarmkit[plot]'"
            ) from None
        click.echo(f"wrote {plot_to}")


def _phylogeny_summary(data, graph, final) -> str:
    from . import lineage as lin

    steps = int(data.attrs["steps_done"])
    times = [round(steps * k / 5) for k in range(1, 6)]
    alive = lin.surviving_lineages(graph, times)
    lines = [
        f"phylogeny of {data.path}",
        f"genomes born        {graph.number_of_nodes()}",
        f"founders            {len(lin.founders(graph))}",
        f"depth               {lin.depth(graph)} births in the longest line of descent",
        f"final population    {len(final)} genomes",
        "surviving lineages  "
        + ", ".join(f"{n} at step {t}" for t, n in zip(times, alive, strict=True)),
    ]
    common = lin.mrca(graph, final)
    if common is None:
        lines.append(
            "MRCA                none: the final population has several founders"
        )
    else:
        node = graph.nodes[common]
        lines.append(
            f"MRCA                genome {common} (robot {node['robot']}, born at "
            f"step {node['birth_step']}, {steps - node['birth_step']} steps "
            f"before the end)"
        )
    return "\n".join(lines)


def _best_genome(data) -> int:
    import numpy as np

    e = data._eval
    if data.fitness_is_sampled and len(e["robot"]):
        # lifetimes differ per robot (odNEAT): each robot's latest evaluation
        last = {}
        for i, r in enumerate(e["robot"].tolist()):
            last[r] = i
        rows = np.array(list(last.values()))
        return int(e["genome"][rows[np.argmax(e["fitness"][rows])]])
    rf = data.robot_fitness
    g = data.generations - 1
    if g < 0:
        raise click.ClickException(f"{data.path}: no complete generation yet")
    robot = int(np.nanargmax(rf[g]))
    row = np.flatnonzero((e["generation"] == g) & (e["robot"] == robot))[0]
    return int(e["genome"][row])


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.argument("genome_id", type=int)
@click.option(
    "--out",
    "-o",
    "out",
    type=click.Path(dir_okay=False),
    help="FILE.png/.pdf/.svg (needs the plot extra) or FILE.graphml/.gexf/.json; "
    "default RUN-genomeID.png.",
)
@_clean_errors
def network(run_file, genome_id, out):
    """Draw or export the network of genome GENOME_ID of RUN_FILE."""
    from pathlib import Path

    from . import lineage as lin
    from .plugins import build_registry, make_manager
    from .store import RunData

    data = RunData(run_file)
    try:
        values = data.genome(genome_id)
    except KeyError as exc:
        raise click.ClickException(exc.args[0]) from None
    ctype = str(data.scenario.get("controller", {}).get("type", ""))
    # installed plugins only: a module a run file names is never imported
    registry = build_registry(make_manager())
    try:
        cls = registry.get("controller", ctype).cls
    except KeyError as exc:
        named = data.scenario.get("scenario", {}).get("plugins", [])
        hint = (
            f" The run names plugin modules {named} in scenario.plugins; swarmkit "
            f"never imports code a run file names: install that plugin as a "
            f"package (a swarmkit.plugins entry point) to draw its genomes."
            if named
            else ""
        )
        raise click.ClickException(f"{run_file}: {exc.args[0]}{hint}") from None
    try:
        graph = cls.genome_graph(values)
    except (NotImplementedError, ValueError) as exc:
        raise click.ClickException(f"{run_file}: genome {genome_id}: {exc}") from None
    path = Path(out or f"{Path(run_file).with_suffix('')}-genome{genome_id}.png")
    if path.suffix.lower() in lin.EXPORT_FORMATS:
        lin.export(graph, path)
    else:
        try:
            from .plots import plot_network
        except ImportError:
            raise click.ClickException(
                "drawing needs matplotlib: pip install 'swarmkit[plot]', or write "
                "FILE.graphml instead"
            ) from None
        try:
            plot_network(
                graph, path, title=f"{Path(run_file).name}, genome {genome_id}"
            )
        except ValueError as exc:  # an unknown image format
            raise click.ClickException(f"{path}: {exc}") from None
    kinds = [d["kind"] for _, d in graph.nodes(data=True)]
    enabled = sum(1 for *_, d in graph.edges(data=True) if d.get("enabled", True))
    click.echo(
        f"wrote {path}: {kinds.count('hidden')} hidden neurons, "
        f"{enabled} enabled links ({graph.number_of_edges()} genes)"
    )


def _lineage_text(graph, genome) -> str:
    from . import lineage as lin

    rows = [
        f"ancestry of genome {genome} (first parents, newest first; 'parent "
        "fitness' is the parent's fitness when it was selected, the entry each "
        "birth adds to the FAEA history)",
        f"{'genome':>8} {'robot':>6} {'birth step':>11} {'fitness':>9} "
        f"{'parent fitness':>15}",
    ]
    for g in lin.lineage(graph, genome):
        n = graph.nodes[g]
        pf = n.get("parent_fitness", float("nan"))
        rows.append(
            f"{g:>8} {n['robot']:>6} {n['birth_step']:>11} {n['fitness']:>9.4g} "
            f"{pf:>15.4g}"
        )
    hist = np.asarray(lin.history(graph, genome))
    hist = hist[~np.isnan(hist)]
    if len(hist):
        rows.append(
            f"history: {len(hist)} entries, mean {hist.mean():.4g}, "
            f"max {hist.max():.4g}, last {hist[-1]:.4g}"
        )
    return "\n".join(rows)


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@_clean_errors
def info(run_file):
    """Print what RUN_FILE holds (for an unfinished run: its working file)."""
    from .store import RunData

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
    from .store import RunFiles
    from .store.checkpoint import checkpoint_step

    if data.status == "complete":
        return []
    ckpt = RunFiles.of(data.path).checkpoint
    step = checkpoint_step(ckpt) if ckpt.exists() else None
    if step is None:
        return [("checkpoint", "none (a rerun starts from step 0)")]
    return [("checkpoint", f"step {step} in {ckpt} (a rerun resumes from there)")]


if __name__ == "__main__":  # pragma: no cover
    main()
