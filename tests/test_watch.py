"""Recorded runs as pictures: snapshots and videos, checked against the file
(numbers, not pixels), and clear errors where there is nothing to draw."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

import swarmkit
from swarmkit.cli import main

imageio = pytest.importorskip("imageio.v2")
pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from swarmkit import testing

    data = testing.small_scenario()
    data["scenario"]["description"] = "a small recorded run"
    data["record"] = {"every": 50}
    out = tmp_path_factory.mktemp("rec")
    return swarmkit.run(data, out=out)


def test_a_snapshot_draws_the_robots_where_the_file_has_them(recorded, tmp_path):
    from swarmkit.render import FrameRenderer

    run = swarmkit.load(recorded)
    renderer = FrameRenderer(run, colour_by="fitness", title="t")
    try:
        rec = renderer.rec
        frame = renderer.draw(rec.index_of(200))
        assert int(frame["step"]) == 200
        np.testing.assert_allclose(
            renderer.bodies.get_offsets(), frame["pose"][:, :2].astype(float)
        )
        active = frame["item_active"]
        drawn = renderer.items.get_facecolors()[:, 3] > 0
        assert np.array_equal(drawn, active)
        strip = renderer.fig.axes[1]
        assert strip.get_xlabel() == "step" and strip.get_ylabel() == "swarm fitness"
        assert renderer.strip.get_xdata()[0] == 200
        assert any(a.get_label() == "<colorbar>" for a in renderer.fig.axes)
        image = renderer.rgb()
        assert image.ndim == 3 and image.shape[2] == 3 and image.std() > 0
    finally:
        renderer.close()


def test_snapshot_command_writes_png_and_pdf(recorded, tmp_path):
    runner = CliRunner()
    png, pdf = tmp_path / "s.png", tmp_path / "s.pdf"
    res = runner.invoke(
        main, ["snapshot", str(recorded), "--step", "230", "-o", str(png)]
    )
    assert res.exit_code == 0, res.output
    assert "step 200 (the frame at or before 230)" in res.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    res = runner.invoke(main, ["snapshot", str(recorded), "-o", str(pdf)])
    assert res.exit_code == 0 and pdf.read_bytes()[:4] == b"%PDF"


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_replay_writes_a_video_with_one_frame_per_recorded_frame(
    recorded, tmp_path, suffix
):
    video = tmp_path / f"run{suffix}"
    res = CliRunner().invoke(
        main,
        ["replay", str(recorded), "-o", str(video), "--size", "320", "--quiet",
         "--start", "100", "--trails", "2"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "7 frames" in res.output  # steps 100, 150, ..., 400
    reader = imageio.get_reader(video)
    frames = [f for f in reader]
    assert len(frames) == 7
    assert frames[0].shape[1] == 320 and frames[0].shape[0] > 320  # the strip


def test_nothing_to_draw_is_a_clear_error(tmp_path, recorded):
    from swarmkit import testing

    data = testing.small_scenario()
    data["record"] = {"every": 0}
    bare = swarmkit.run(data, out=tmp_path)
    for command in (["snapshot", str(bare)], ["replay", str(bare)]):
        res = CliRunner().invoke(main, command)
        assert res.exit_code == 1 and "has no recording" in res.output
        assert "Traceback" not in res.output
    res = CliRunner().invoke(main, ["snapshot", str(recorded), "--colour-by", "led"])
    assert res.exit_code == 1 and "cannot colour by 'led'" in res.output
    res = CliRunner().invoke(main, ["replay", str(recorded), "-o", "x.avi"])
    assert res.exit_code == 1 and ".mp4, .webm or .gif" in res.output


def test_led_colours_use_the_items_palette(tmp_path):
    from pathlib import Path

    from swarmkit.render import FrameRenderer, item_palette
    from swarmkit.runner import execute, prepare_scenario

    root = Path(__file__).resolve().parent.parent
    sc = prepare_scenario(
        root / "scenarios/collaborative-foraging.toml",
        steps=100,
        overrides=["robot.count=20", "world.items.count=20", "record.every=50"],
    )
    run = swarmkit.load(execute(sc, out=tmp_path).path)
    renderer = FrameRenderer(run)
    try:
        assert renderer.colour_by == "led"
        frame = renderer.draw(1)
        palette = item_palette(8)
        expected = palette[frame["state.led"]]
        np.testing.assert_allclose(renderer.bodies.get_facecolors(), expected)
        legend = renderer.ax.get_legend()
        assert legend.get_title().get_text() == "LED colour"
    finally:
        renderer.close()
