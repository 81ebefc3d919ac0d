"""`swarmkit run` and `swarmkit validate`."""

from __future__ import annotations

import sys

import click

from .base import clean_errors, main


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
@click.option("--view", "live", is_flag=True,
              help="Watch the run live in the browser (a single run).")  # fmt: skip
@click.option("--port", type=click.IntRange(0, 65535), default=0,
              help="Port of --view on 127.0.0.1 (default: a free one).")  # fmt: skip
@click.option("--no-browser", is_flag=True, help="--view: print the address only.")
@clean_errors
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
    live,
    port,
    no_browser,
):
    """Run SCENARIO: one run, or every sweep condition x replicate.

    A scenario with open sweep axes, or more than one replicate, is an
    experiment: all its runs go into one folder (--out), with an index;
    running it again keeps finished runs and redoes the others.
    """
    from ..experiment import is_experiment
    from ..runner import execute, prepare_scenario
    from ..store import RunData

    sc = prepare_scenario(scenario, seed=seed, steps=steps, overrides=list(overrides))
    fixed = [o.split("=", 1)[0].strip() for o in overrides]
    narrowed = dict(_parse_axis(a) for a in axes)
    if narrowed or is_experiment(sc, fixed, replicates):
        if live:
            raise click.ClickException(
                f"{scenario}: --view shows one run, and this is an experiment; "
                f"watch its runs afterwards with: swarmkit view FOLDER"
            )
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
    feed = _live_view(port, not no_browser) if live else None
    try:
        result = execute(
            sc,
            out=out,
            overwrite=overwrite,
            observers=[feed] if feed else [],
            progress=not quiet,
            notify=lambda text: click.echo(text, err=True),
        )
    except BaseException:
        if feed is not None:
            feed.stopped("interrupted")
        raise
    data = RunData(result.path)
    if result.reused:
        click.echo(
            f"{result.path} already holds this run (same scenario and seed, "
            f"complete); kept it. Use --overwrite to run it again."
        )
    click.echo(summary_text(data))
    if feed is not None:
        from .viewing import wait_for_ctrl_c

        feed.finished(result.path)
        wait_for_ctrl_c("the run is complete; the viewer shows its file until Ctrl-C")


def _live_view(port: int, browser: bool):
    from ..viewer.live import LiveFeed
    from ..viewer.server import Viewer
    from .viewing import start_server

    feed = LiveFeed()
    start_server(Viewer(None, live=feed), port, browser)
    return feed


def _parse_axis(text: str) -> tuple[str, list]:
    import tomllib

    from ..errors import ScenarioError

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
    from ..display import ExperimentDisplay
    from ..experiment import run_experiment

    display = None if quiet else ExperimentDisplay()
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
            progress=display,
        )
    except KeyboardInterrupt:
        _close(display)
        click.echo(
            "\nswarmkit: interrupted; complete runs are kept, interrupted ones are "
            "closed and readable. Run the same command again to finish.",
            err=True,
        )
        sys.exit(130)
    finally:
        _close(display)
    click.echo(experiment_text(result))
    table = condition_table(result.folder)
    if table:
        click.echo(table)
    if result.failed:
        lines = [f"  {file}: {error}" for file, error in result.errors]
        others = result.total - result.failed
        went_on = f"the other {others} went on" if others else "no run of it completed"
        raise click.ClickException(
            f"{result.failed} of {result.total} runs failed; {went_on}:\n"
            + "\n".join(lines)
        )


def _close(display) -> None:
    if display is not None:
        display.close()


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


def condition_table(folder) -> str:
    """The main measure per condition: f_c (mean swarm fitness over the last
    10 % of generations), median and interquartile range over the runs."""
    import numpy as np

    from .. import metrics
    from ..errors import SwarmkitError
    from ..report import load_experiment

    try:
        exp = load_experiment(folder)
        per_condition, _ = exp.measures()
    except SwarmkitError:
        return ""  # nothing complete to summarise
    width = max(len("condition"), *(len(c) for c in per_condition))
    lines = [
        "f_c (mean swarm fitness over the last 10 % of generations) per condition:",
        f"  {'condition':<{width}}  runs   median  [q1, q3]",
    ]
    for c, measures in per_condition.items():
        values = measures["f_c"]
        q1, med, q3 = metrics.quartiles(values[np.isfinite(values)])
        lines.append(
            f"  {c:<{width}}  {len(values):>4}  {med:>7.4g}  [{q1:.4g}, {q3:.4g}]"
        )
    return "\n".join(lines)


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
@clean_errors
def validate(scenario, overrides):
    """Check SCENARIO (and overrides) without running it: every value, and
    the assembly (every component set up together, no step taken)."""
    from ..runner import check_assembly
    from ..scenario import load_scenario

    sc = load_scenario(scenario, list(overrides))
    check_assembly(sc)
    n = sc.setup.robot.params.count
    sweep = f", sweep over {', '.join(sc.sweep)}" if sc.sweep else ""
    click.echo(
        f"{scenario}: valid ({sc.meta.name}: {n} robots, {sc.meta.steps} steps{sweep})"
    )
