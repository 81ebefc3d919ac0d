"""The viewer in a real headless Chromium: the page loads without console
errors, scrubbing and stepping show the file's positions (numbers from the
page's `window.swarmkitViewer`, not pixels), clicking a robot shows its
genome and ancestry, the network button draws an odNEAT genome, the run
picker switches runs, the export opens from a file, and the live view
advances while a run goes on. Screenshots go to test-artifacts/.

Needs Chromium and its driver (Debian: `apt-get install chromium
chromium-driver`; `.ci/run` installs them); without them these tests skip
and say so.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import default_signals

import swarmkit
from swarmkit import testing
from swarmkit.viewer.server import Viewer, ViewerServer

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium not installed")
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.support.ui import Select  # noqa: E402

ARTIFACTS = Path(os.environ.get("SWARMKIT_TEST_ARTIFACTS", "test-artifacts"))


def _chromium() -> tuple[str, str] | None:
    browser = next(
        (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
         if shutil.which(n)), None,
    )  # fmt: skip
    driver = shutil.which("chromedriver")
    return (browser, driver) if browser and driver else None


@pytest.fixture(scope="module")
def browser():
    found = _chromium()
    if found is None:
        pytest.skip(
            "no Chromium: the browser tests need chromium and chromedriver "
            "(Debian: apt-get install chromium chromium-driver)"
        )
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = found[0]
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu",
                "--disable-dev-shm-usage", "--window-size=1300,950"):  # fmt: skip
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(found[1]), options=options)
    driver.set_script_timeout(20)
    yield driver
    driver.quit()


def open_page(driver, url: str) -> dict:
    driver.get(url)
    wait_for(driver, "return window.swarmkitViewer && window.swarmkitViewer.ready")
    return state(driver)


def wait_for(driver, script: str, timeout: float = 15.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for: {script}")


def state(driver) -> dict:
    return driver.execute_script("return window.swarmkitViewer.state()")


def console_errors(driver) -> list:
    logs = driver.get_log("browser")
    page = driver.execute_script("return window.swarmkitViewer.errors")
    return [e for e in logs if e["level"] == "SEVERE"] + page


def shot(driver, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / name
    driver.save_screenshot(str(path))
    return path


def drawn_xy(s: dict) -> np.ndarray:
    return np.array([[r["x"], r["y"]] for r in s["robots"]])


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    data = testing.small_scenario(scenario__steps=800)
    data["scenario"]["description"] = "browser test run"
    data["record"] = {"every": 10}  # 81 frames: three blocks of 32
    return swarmkit.run(data, out=tmp_path_factory.mktemp("b"))


@pytest.fixture(scope="module")
def served(recorded):
    server = ViewerServer(Viewer(recorded))
    server.start()
    yield server
    server.shutdown()
    server.server_close()


def test_scrubbing_and_stepping_show_the_files_positions(browser, served, recorded):
    rec = swarmkit.load(recorded).recording()
    s = open_page(browser, served.url)
    assert s["mode"] == "file" and s["n_frames"] == rec.n_frames == 81
    np.testing.assert_allclose(drawn_xy(s), rec.frame(0)["pose"][:, :2], atol=0.01)
    # the slider, as a user drags it, to a frame in a block not loaded yet
    browser.execute_script(
        "const s = document.getElementById('scrub'); s.value = 70;"
        "s.dispatchEvent(new Event('input'));"
    )
    wait_for(browser, "return window.swarmkitViewer.state().frame === 70")
    s = state(browser)
    assert s["step"] == rec.steps[70] == 700 and s["cursor_step"] == 700
    np.testing.assert_allclose(drawn_xy(s), rec.frame(70)["pose"][:, :2], atol=0.01)
    heading = [r["heading"] for r in s["robots"]]
    np.testing.assert_allclose(heading, rec.frame(70)["pose"][:, 2], atol=0.001)
    ActionChains(browser).send_keys("\ue014").perform()  # the right arrow key
    wait_for(browser, "return window.swarmkitViewer.state().frame === 71")
    np.testing.assert_allclose(
        drawn_xy(state(browser)), rec.frame(71)["pose"][:, :2], atol=0.01
    )
    assert "step 710 of 800" in browser.find_element("id", "step-label").text
    assert console_errors(browser) == []


def test_play_colour_and_trails(browser, served):
    open_page(browser, served.url)
    browser.find_element("id", "play").click()
    wait_for(browser, "return window.swarmkitViewer.state().frame >= 5")
    browser.find_element("id", "play").click()
    assert state(browser)["playing"] is False
    before = [r["colour"] for r in state(browser)["robots"]]
    Select(browser.find_element("id", "colour-by")).select_by_value("fitness")
    wait_for(browser, "return window.swarmkitViewer.state().colour_by === 'fitness'")
    after = [r["colour"] for r in state(browser)["robots"]]
    assert after != before and all(c.startswith("rgb(") for c in after)
    assert "fitness so far" in browser.find_element("id", "legend").text
    browser.find_element("id", "trails").click()
    assert console_errors(browser) == []


def test_clicking_a_robot_shows_its_genome_and_ancestry(browser, served, recorded):
    run = swarmkit.load(recorded)
    rec, graph = run.recording(), run.phylogeny()
    open_page(browser, served.url)
    browser.execute_script("return window.swarmkitViewer.seek(60)")
    genomes = rec.frame(60)["genome"]
    k = int(np.argmax([graph.in_degree(int(g)) for g in genomes]))  # has a parent
    at = browser.execute_script(
        "return window.swarmkitViewer.screenOf(arguments[0])", k
    )
    canvas = browser.find_element("id", "arena")
    w, h = canvas.size["width"], canvas.size["height"]
    ActionChains(browser).move_to_element_with_offset(
        canvas, int(round(at["x"] - w / 2)), int(round(at["y"] - h / 2))
    ).click().perform()
    wait_for(
        browser, "const d = window.swarmkitViewer.state().details; return d && d.known"
    )
    s = state(browser)
    assert s["selected"] == k and s["details"]["genome"] == int(genomes[k])
    cell = browser.find_element("css selector", '#robot-info td[data-key="genome"]')
    assert cell.text == str(genomes[k])
    parents = sorted(graph.predecessors(int(genomes[k])))
    assert s["details"]["parents"] == parents
    assert browser.find_element("id", "parents").text == ", ".join(map(str, parents))
    browser.find_element("id", "draw-network").click()  # the perceptron's network
    wait_for(browser, "return window.swarmkitViewer.state().network")
    net = state(browser)["network"]
    assert net["available"] and (net["nodes"], net["edges"]) == (21, 38)
    path = shot(browser, "viewer-robot-selected.png")
    assert path.stat().st_size > 10_000
    assert console_errors(browser) == []


def test_the_network_button_draws_an_odneat_genome(browser, tmp_path):
    from test_odneat import odneat_scenario

    data = odneat_scenario(scenario__steps=300)
    data["record"] = {"every": 20}
    path = swarmkit.run(data, out=tmp_path)
    server = ViewerServer(Viewer(path))
    server.start()
    try:
        open_page(browser, server.url)
        browser.execute_script("return window.swarmkitViewer.seek(10)")
        browser.execute_script(
            "const c = document.getElementById('arena'), r = c.getBoundingClientRect();"
            "const p = window.swarmkitViewer.screenOf(0);"
            "c.dispatchEvent(new MouseEvent('click', {clientX: r.left + p.x,"
            " clientY: r.top + p.y, bubbles: true}));"
        )
        wait_for(browser, "return window.swarmkitViewer.state().selected === 0")
        button = browser.find_element("id", "draw-network")
        wait_for(browser, "return !document.getElementById('draw-network').hidden")
        button.click()
        wait_for(browser, "return window.swarmkitViewer.state().network")
        net = state(browser)["network"]
        genome = int(swarmkit.load(path).recording().frame(10)["genome"][0])
        graph = swarmkit.load(path)
        from swarmkit.networks import genome_graph

        expected = genome_graph(graph, genome)
        assert net["available"] and net["genome"] == genome
        assert net["nodes"] == expected.number_of_nodes()
        assert net["edges"] == expected.number_of_edges()
        assert "hidden neurons" in browser.find_element("id", "network-legend").text
        shot(browser, "viewer-network.png")
        assert console_errors(browser) == []
    finally:
        server.shutdown()
        server.server_close()


def test_the_run_picker_switches_runs(browser, tmp_path):
    import tomli_w

    data = testing.small_scenario(scenario__steps=200)
    data["scenario"]["replicates"] = 2
    toml = tmp_path / "s.toml"
    toml.write_bytes(tomli_w.dumps(data).encode())
    folder = tmp_path / "exp"
    res = subprocess.run(
        [sys.executable, "-m", "swarmkit.cli", "run", str(toml), "--out", str(folder),
         "--quiet"], capture_output=True, text=True, preexec_fn=default_signals,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    # an index from someone else: its labels are shown as text, never as HTML
    index = folder / "index.csv"
    rows = index.read_text().splitlines()
    cond = rows[0].split(",").index("condition")
    cells = rows[2].split(",")
    cells[cond] = "<img src=x onerror=window.pwned=1>"
    index.write_text("\n".join([*rows[:2], ",".join(cells), *rows[3:]]) + "\n")
    viewer = Viewer(folder)
    server = ViewerServer(viewer)
    server.start()
    try:
        open_page(browser, server.url)
        picker = Select(browser.find_element("id", "run-picker"))
        assert (
            len(picker.options) == 2
            and browser.find_element("id", "run-picker").is_displayed()
        )
        assert picker.options[1].text.startswith("<img src=x")
        assert browser.execute_script("return window.pwned") is None
        picker.select_by_value("1")
        wait_for(browser, "return window.swarmkitViewer.state().run === '1'")
        second = Path(viewer._runs[1]["file"])
        rec = swarmkit.load(second).recording()
        np.testing.assert_allclose(
            drawn_xy(state(browser)), rec.frame(0)["pose"][:, :2], atol=0.01
        )
        assert second.name in browser.find_element("id", "run-info").text
        assert console_errors(browser) == []
    finally:
        server.shutdown()
        server.server_close()


def test_the_export_opens_from_a_file(browser, recorded, tmp_path):
    from swarmkit.viewer.export import write_export

    page = write_export(recorded, tmp_path / "run.html")
    s = open_page(browser, page.resolve().as_uri())
    rec = swarmkit.load(recorded).recording()
    assert s["mode"] == "export" and s["n_frames"] == rec.n_frames
    browser.execute_script("return window.swarmkitViewer.seek(40)")
    np.testing.assert_allclose(
        drawn_xy(state(browser)), rec.frame(40)["pose"][:, :2], atol=0.01
    )
    assert console_errors(browser) == []


def test_the_live_view_advances_while_the_run_goes_on(browser, tmp_path):
    import tomli_w

    data = testing.small_scenario(scenario__steps=150_000)
    toml = tmp_path / "live.toml"
    toml.write_bytes(tomli_w.dumps(data).encode())
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmkit.cli", "run", str(toml), "--out",
         str(tmp_path / "out"), "--view", "--no-browser", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=default_signals,
    )  # fmt: skip
    try:
        line = proc.stderr.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert url, line
        s = open_page(browser, url.group(0))
        assert s["mode"] == "live"
        first = wait_for(browser, "return window.swarmkitViewer.state().step")
        # the view moves on by itself: poll for a later step, not a fixed wait
        wait_for(browser, f"return window.swarmkitViewer.state().step > {first}")
        later = state(browser)
        assert later["live_status"] == "running" and later["step"] > first
        shot(browser, "viewer-live.png")
        wait_for(
            browser, "return window.swarmkitViewer.state().live_status === 'complete'",
            timeout=120,
        )  # fmt: skip
        browser.find_element("id", "open-finished").click()
        wait_for(
            browser, "const v = window.swarmkitViewer; "
            "return v && v.ready && v.state().mode === 'file'",
        )  # fmt: skip
        assert console_errors(browser) == []
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "status          complete" in out
