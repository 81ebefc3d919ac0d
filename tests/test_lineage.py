"""Phylogeny helpers on hand-built graphs, the final population, the
`swarmkit phylogeny` command and export round trips."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
from click.testing import CliRunner

import swarmkit
from swarmkit import lineage as lin
from swarmkit import testing
from swarmkit.cli import main


def tree() -> nx.DiGraph:
    """Founders 0 (robot 0) and 1 (robot 1); 0 -> 2 -> 4, 0 -> 3 -> 5, 1 -> 6.

    Robot 0 carries 0, then 2 (step 10), then 4 (step 30); robot 1 carries 1,
    then 3 (step 12), then 5 (step 31); robot 2 carries 6 (step 5).
    """
    g = nx.DiGraph()
    nodes = {
        0: (0, 0),
        1: (1, 0),
        2: (0, 10),
        3: (1, 12),
        4: (0, 30),
        5: (1, 31),
        6: (2, 5),
    }
    for gid, (robot, step) in nodes.items():
        g.add_node(gid, robot=robot, birth_step=step, fitness=float(gid))
    g.add_edges_from([(0, 2), (2, 4), (0, 3), (3, 5), (1, 6)])
    return g


def test_ancestors_descendants_lineage_founders():
    g = tree()
    assert lin.ancestors(g, 4) == [2, 0]
    assert lin.descendants(g, 0) == [2, 3, 4, 5]
    assert lin.lineage(g, 5) == [5, 3, 0]
    assert sorted(lin.founders(g)) == [0, 1]
    assert lin.depth(g) == 2


def test_mrca_and_pruning_to_survivors():
    g = tree()
    assert lin.mrca(g, [4, 5]) == 0
    assert lin.mrca(g, [2, 4]) == 2  # an ancestor of the other
    assert lin.mrca(g, [4, 6]) is None  # two founders
    pruned = lin.prune_to(g, [4, 5])
    assert sorted(pruned) == [0, 2, 3, 4, 5]
    assert pruned.nodes[4] == g.nodes[4]


def test_surviving_lineages_over_time():
    g = tree()
    # at step 0 robots 0, 1 carry founders 0 and 1; robot 2 has nothing yet
    # at 6: robot 2 carries 6 (lineage 1); at 12: robot 1 carries 3 (lineage 0)
    assert lin.surviving_lineages(g, [0, 6, 12, 40]) == [2, 2, 2, 2]
    g.remove_edge(1, 6)
    g.add_edge(2, 6)  # now 6 descends from 0
    g.nodes[6]["birth_step"] = 11
    assert lin.surviving_lineages(g, [0, 12]) == [2, 1]


@pytest.mark.parametrize("suffix", [".graphml", ".gexf", ".json"])
def test_export_round_trips(tmp_path, suffix):
    g = tree()
    g.nodes[6]["fitness"] = math.nan
    g.nodes[6]["parent_fitness"] = math.nan  # founders' have none: NaN too
    path = tmp_path / f"tree{suffix}"
    lin.export(g, path)
    if suffix == ".graphml":
        back = nx.read_graphml(path, node_type=int)
    elif suffix == ".gexf":
        back = nx.read_gexf(path, node_type=int)
    else:

        def strict(name):
            raise ValueError(f"{name} is not JSON")

        raw = json.loads(path.read_text(), parse_constant=strict)
        assert raw["nodes"][[n["id"] for n in raw["nodes"]].index(6)]["fitness"] is None
        back = nx.node_link_graph(raw, edges="edges")
    assert sorted(back.edges) == sorted(g.edges)
    assert back.nodes[4]["robot"] == 0 and back.nodes[4]["birth_step"] == 30
    assert float(back.nodes[4]["fitness"]) == 4.0
    with pytest.raises(ValueError, match="unknown export format"):
        lin.export(g, tmp_path / "tree.txt")


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("phylo")
    return swarmkit.run(testing.small_scenario(scenario__steps=600), out=out)


def test_final_population_is_stored(run_file):
    run = swarmkit.load(run_file)
    g = run.phylogeny()
    final = run.final_genome_ids
    assert len(final) == run.n_robots and all(int(x) in g for x in final)
    # each robot's final genome is the last one it created
    for robot, gid in enumerate(final.tolist()):
        born = [n for n, d in g.nodes(data=True) if d["robot"] == robot]
        assert gid == max(born, key=lambda n: g.nodes[n]["birth_step"])
    # final_genomes are the genomes themselves, the same as genome(id)
    genomes = run.final_genomes
    assert len(genomes) == run.n_robots
    for gid, values in zip(final.tolist(), genomes, strict=True):
        assert np.array_equal(values, run.genome(gid)) and values.dtype.kind == "f"


def test_phylogeny_command(run_file, tmp_path):
    runner = CliRunner()
    out = runner.invoke(main, ["phylogeny", str(run_file)]).output
    for key in (
        "genomes born",
        "founders",
        "depth",
        "final population",
        "surviving lineages",
        "MRCA",
    ):
        assert key in out
    best = runner.invoke(main, ["phylogeny", str(run_file), "--best"]).output
    assert best.startswith("ancestry of genome") and "birth step" in best
    res = runner.invoke(main, ["phylogeny", str(run_file), "--lineage", "999999"])
    assert res.exit_code == 1 and "no genome with id 999999" in res.output
    path = tmp_path / "survivors.graphml"
    res = runner.invoke(
        main,
        [
            "phylogeny",
            str(run_file),
            "--survivors",
            "--export",
            str(path),
            "--plot",
            str(tmp_path / "tree.png"),
        ],
    )
    assert res.exit_code == 0, res.output
    back = nx.read_graphml(path, node_type=int)
    final = swarmkit.load(run_file).final_genome_ids
    assert set(final.tolist()) <= set(back)
    assert (tmp_path / "tree.png").stat().st_size > 1000
    res = runner.invoke(main, ["phylogeny", str(run_file), "--export", "x.txt"])
    assert res.exit_code == 1 and "unknown export format" in res.output


def test_a_tree_too_large_to_draw_is_pruned_to_the_survivors(
    run_file, tmp_path, monkeypatch
):
    pytest.importorskip("matplotlib")
    from click.testing import CliRunner

    from swarmkit.cli import analysis, main

    run = swarmkit.load(run_file)
    total = run.phylogeny().number_of_nodes()
    kept = lin.prune_to(
        run.phylogeny(), run.final_genome_ids.tolist()
    ).number_of_nodes()
    monkeypatch.setattr(analysis, "MAX_DRAWN_GENOMES", total - 1)
    res = CliRunner().invoke(main, ["phylogeny", str(run_file), "--plot",
                                    str(tmp_path / "t.png")])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert f"{total} genomes are too many to draw" in res.output
    assert f"ancestry of the final population ({kept} genomes)" in res.output
    assert (tmp_path / "t.png").stat().st_size > 1000
