"""`swarmkit report`, `swarmkit phylogeny` and `swarmkit network`."""

from __future__ import annotations

import click
import numpy as np

from .base import clean_errors, main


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
@click.option(
    "--correction", type=click.Choice(["holm", "bh", "none"]), default="holm",
    show_default=True,
    help="Multiple-comparison correction within each measure: Holm, "
    "Benjamini-Hochberg or none.",
)  # fmt: skip
@click.option("--full", is_flag=True, help="List every comparison, not only "
              "the significant ones.")  # fmt: skip
@clean_errors
def report(experiment, budget, target_frac, out, no_plots, correction, full):
    """Online measures, statistics and figures of an EXPERIMENT folder."""
    from ..report import write_report

    text, _ = write_report(
        experiment,
        budget=budget,
        target_frac=target_frac,
        out=out,
        plots=False if no_plots else None,
        correction=correction,
        full=full,
    )
    click.echo(text)


#: above this many genomes, --plot draws the final population's ancestry
MAX_DRAWN_GENOMES = 3000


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
@clean_errors
def phylogeny(run_file, lineage_of, best, export_to, survivors, plot_to):
    """Summarise, trace, export or draw the phylogeny of RUN_FILE."""
    from .. import lineage as lin
    from ..store import RunData

    data = RunData(run_file)
    graph = data.phylogeny()
    final = [int(g) for g in data.final_genome_ids if int(g) in graph]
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
        pruned = survivors
        if not survivors and part.number_of_nodes() > MAX_DRAWN_GENOMES:
            part, pruned = lin.prune_to(graph, final), True
            click.echo(
                f"note: {graph.number_of_nodes()} genomes are too many to draw "
                f"legibly (more than {MAX_DRAWN_GENOMES}); drawing the ancestry of "
                f"the final population ({part.number_of_nodes()} genomes)"
            )
        try:
            lin.plot_tree(
                part,
                plot_to,
                title=f"{data.path.name}"
                + (
                    f" — ancestry of the final population ({part.number_of_nodes()} "
                    f"of {graph.number_of_nodes()} genomes)"
                    if pruned
                    else f" — {graph.number_of_nodes()} genomes"
                ),
            )
        except ImportError:
            raise click.ClickException(
                "--plot needs the plot extra: pip install 'swarmkit[plot]'"
            ) from None
        click.echo(f"wrote {plot_to}")


def _phylogeny_summary(data, graph, final) -> str:
    from .. import lineage as lin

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
@clean_errors
def network(run_file, genome_id, out):
    """Draw or export the network of genome GENOME_ID of RUN_FILE."""
    from pathlib import Path

    from .. import lineage as lin
    from ..networks import NoNetwork, genome_graph
    from ..store import RunData

    data = RunData(run_file)
    try:
        graph = genome_graph(data, genome_id)
    except NoNetwork as exc:
        raise click.ClickException(str(exc)) from None
    path = Path(out or f"{Path(run_file).with_suffix('')}-genome{genome_id}.png")
    if path.suffix.lower() in lin.EXPORT_FORMATS:
        lin.export(graph, path)
    else:
        try:
            from ..plots import plot_network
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
    from .. import lineage as lin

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
