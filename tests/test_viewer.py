"""The viewer without a browser: its JSON against the file, the server's
routes and refusals, the export's size cap, the live feed leaving the run
file unchanged, and clear errors where there is nothing to show."""

from __future__ import annotations

import json
import urllib.error
import urllib.request

import numpy as np
import pytest
from click.testing import CliRunner

import swarmkit
from swarmkit import testing
from swarmkit.cli import main
from swarmkit.viewer.export import export_html
from swarmkit.viewer.live import LiveFeed
from swarmkit.viewer.payload import RunView
from swarmkit.viewer.server import Viewer, ViewerServer


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    data = testing.small_scenario()
    data["record"] = {"every": 20}
    return swarmkit.run(data, out=tmp_path_factory.mktemp("rec"))


@pytest.fixture(scope="module")
def server(recorded):
    srv = ViewerServer(Viewer(recorded))
    srv.start()
    yield srv
    srv.shutdown()
    srv.server_close()


def get(server, path):
    try:
        with urllib.request.urlopen(server.url + path.lstrip("/"), timeout=10) as r:
            return r.status, r.headers["Content-Type"], r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers["Content-Type"], exc.read()


def test_frames_are_the_files_numbers(recorded):
    view = RunView(recorded)
    rec = swarmkit.load(recorded).recording()
    block = view.frames(3, 5)
    assert block["step"] == rec.steps[3:8].tolist()
    pose = np.array(block["pose"])
    np.testing.assert_allclose(
        pose[..., :2], rec.frames(3, 8)["pose"][..., :2], atol=0.005
    )
    assert block["genome"] == rec.frames(3, 8)["genome"].tolist()
    founders = swarmkit.load(recorded).founders()
    assert block["founder"][0] == [founders[g] for g in block["genome"][0]]
    assert json.dumps(block, allow_nan=False)  # nothing JSON cannot carry


def test_meta_describes_the_scene_and_colour_options(recorded):
    meta = RunView(recorded).meta()
    data = swarmkit.load(recorded)
    assert meta["n_robots"] == data.n_robots
    assert meta["steps"] == data.recording().steps.tolist()
    keys = [o["key"] for o in meta["colour_options"]]
    assert keys[:3] == ["lineage", "genome", "fitness"]
    fit = next(o for o in meta["colour_options"] if o["key"] == "fitness")
    values = data.recording().read("fitness")
    assert fit["lo"] == pytest.approx(values.min()) and fit["hi"] == pytest.approx(
        values.max()
    )
    assert meta["fitness"]["values"] == pytest.approx(data.swarm_fitness.tolist())
    assert meta["network_note"] == ""  # the perceptron describes its genomes
    net = RunView(recorded).network(0)
    assert net["available"] and len(net["edges"]) == 38 and len(net["nodes"]) == 21


def test_robot_details_follow_the_phylogeny(recorded):
    view = RunView(recorded)
    graph = swarmkit.load(recorded).phylogeny()
    child = max(g for g in graph if graph.in_degree(g))
    det = view.robot(child)
    assert det["known"] and det["parents"] == sorted(graph.predecessors(child))
    assert det["ancestors"][0]["genome"] == min(graph.predecessors(child))
    assert det["n_ancestors"] == len(det["ancestors"]) >= 1
    assert det["ancestors"][-1]["genome"] in [
        g for g in graph if not graph.in_degree(g)
    ]
    assert view.robot(10**9) == {"genome": 10**9, "known": False}


def test_the_server_answers_the_page_and_refuses_the_rest(server, recorded):
    assert server.server_address[0] == "127.0.0.1"
    status, ctype, body = get(server, "/")
    assert status == 200 and ctype.startswith("text/html")
    assert b'src="/static/viewer.js"' in body and b"http" not in body.split(b"<body")[1]
    status, ctype, body = get(server, "/static/viewer.js")
    assert status == 200 and b"swarmkitViewer" in body and b"https://" not in body
    runs = json.loads(get(server, "/api/runs")[2])
    assert runs == {"runs": [{"key": "0", "label": recorded.name}], "live": False}
    frames = json.loads(get(server, "/api/frames?run=0&start=2&count=3")[2])
    assert frames["step"] == [40, 60, 80]
    for bad in ("/static/../../etc/passwd", "/static/index.py", "/nothing"):
        assert get(server, bad)[0] == 404
    rebound = urllib.request.Request(
        server.url + "api/runs", headers={"Host": "evil.example:80"}
    )
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(rebound, timeout=10)
    assert refused.value.code == 403
    status, _, body = get(server, "/api/meta?run=7")
    assert status == 400 and "no run" in json.loads(body)["error"]
    status, _, body = get(server, "/api/robot?run=0&genome=x")
    assert status == 400 and "error" in json.loads(body)


def test_an_experiment_folder_offers_its_runs(tmp_path):
    data = testing.small_scenario(scenario__steps=200)
    data["scenario"]["replicates"] = 2
    folder = tmp_path / "exp"
    res = CliRunner().invoke(
        main, ["run", _toml(tmp_path, data), "--out", str(folder), "--quiet"]
    )
    assert res.exit_code == 0, res.output
    viewer = Viewer(folder)
    runs = viewer.runs()["runs"]
    assert len(runs) == 2 and runs[1]["label"].endswith("replicate 1")
    assert viewer.view("1").meta()["n_robots"] == data["robot"]["count"]


def _toml(folder, data) -> str:
    import tomli_w

    path = folder / "s.toml"
    path.write_bytes(tomli_w.dumps(data).encode())
    return str(path)


def test_a_run_without_recording_gets_a_clear_error(tmp_path):
    data = testing.small_scenario(scenario__steps=100)
    data["record"] = {"every": 0}
    path = swarmkit.run(data, out=tmp_path)
    export = ["view", str(path), "--export", str(tmp_path / "x.html")]
    for args in (["view", str(path), "--no-browser"], export):
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 1
        assert "has no recording" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "x.html").exists()


def test_export_is_self_contained_and_within_its_cap(tmp_path):
    data = testing.small_scenario(scenario__steps=2000)
    data["record"] = {"every": 5}
    recorded = swarmkit.run(data, out=tmp_path)
    out = tmp_path / "run.html"
    res = CliRunner().invoke(main, ["view", str(recorded), "--export", str(out)])
    assert res.exit_code == 0, res.output
    page = out.read_text()
    assert "/static/" not in page and "http://" not in page and "https://" not in page
    data = json.loads(_embedded(page))
    rec = swarmkit.load(recorded).recording()
    assert data["run"]["meta"]["steps"] == rec.steps.tolist()  # all frames fit
    shown = {g for row in data["run"]["frames"]["genome"] for g in row}
    assert shown <= {int(g) for g in data["run"]["phylogeny"]}
    # a cap below the full size keeps every k-th frame and stays under it
    full = len(page.encode())
    small = export_html(recorded, max_mb=0.6 * full / 1e6)
    assert len(small.encode()) <= 0.6 * full
    meta = json.loads(_embedded(small))["run"]["meta"]
    k = meta["decimated"]
    assert k >= 2 and meta["steps"] == rec.steps[::k].tolist()


def _embedded(page: str) -> str:
    start = page.index('<script id="swarmkit-data" type="application/json">')
    body = page[start:].split(">", 1)[1]
    return body[: body.index("</script>")].replace("<\\/", "</")


def test_show_gives_an_inline_viewer(recorded, tmp_path):
    shown = swarmkit.load(recorded).show(max_mb=2)
    html = shown._repr_html_()
    assert html.startswith("<iframe srcdoc=") and "swarmkitViewer" in html
    assert "&lt;script" in html  # the page is escaped into the attribute
    assert shown.save(tmp_path / "s.html").read_text() == shown.page


def test_the_live_feed_leaves_the_run_file_unchanged(tmp_path):
    data = testing.small_scenario(scenario__steps=400)
    data["record"] = {"every": 40}
    plain = swarmkit.run(data, out=tmp_path / "plain")
    feed = LiveFeed(rate=1e6)  # shares a frame at every look
    watched = swarmkit.run(data, out=tmp_path / "live", observers=[feed])
    a, b = testing.datasets(plain), testing.datasets(watched)
    assert a.keys() == b.keys()
    for key in a:
        floats = np.asarray(a[key]).dtype.kind == "f"
        assert np.array_equal(a[key], b[key], equal_nan=floats), key
    first = feed.poll(-1)
    assert first["meta"]["n_robots"] == data["robot"]["count"]
    assert first["status"] == "finished" and first["frame"]["step"] == 400
    np.testing.assert_allclose(
        np.array(first["frame"]["pose"])[:, :2],
        swarmkit.load(watched).recording().frame(-1)["pose"][:, :2],
        atol=0.001,
    )
    assert "frame" not in feed.poll(first["seq"])  # nothing newer


def test_the_view_command_serves_until_ctrl_c_and_refuses_a_busy_port(recorded):
    import re
    import signal
    import subprocess
    import sys

    from conftest import default_signals

    cmd = [sys.executable, "-m", "swarmkit.cli", "view", str(recorded), "--no-browser"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_signals)  # fmt: skip
    try:
        line = proc.stderr.readline()
        url = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert url, line
        with urllib.request.urlopen(url.group(0) + "api/runs", timeout=10) as r:
            assert json.loads(r.read())["runs"][0]["label"] == recorded.name
        busy = subprocess.run([*cmd, "--port", url.group(1)], capture_output=True,
                              text=True, preexec_fn=default_signals)  # fmt: skip
        assert busy.returncode == 1 and "Traceback" not in busy.stderr
        assert f"cannot listen on 127.0.0.1:{url.group(1)}" in busy.stderr
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0 and "viewer stopped" in err
