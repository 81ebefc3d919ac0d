"""`swarmkit snapshot` and `swarmkit replay`: recorded runs as pictures."""

from __future__ import annotations

from pathlib import Path

import click

from ..display import track
from .base import clean_errors, main

COLOUR_HELP = (
    "What colours the robots: led, lineage (founder), genome, fitness, or a "
    "recorded state name (e.g. energy); auto: led if recorded, else lineage."
)
VIDEO_SUFFIXES = (".mp4", ".webm", ".gif")


def _renderer(run_file, colour_by, trails, size, legend, strip):
    try:
        from ..render import FrameRenderer
    except ImportError:
        raise click.ClickException(
            "pictures need the plot extra: pip install 'swarmkit[plot]'"
        ) from None
    from ..store import RunData

    data = RunData(run_file)
    title = (
        data.scenario.get("scenario", {}).get("description")
        or data.attrs["scenario_name"]
    )
    return FrameRenderer(
        data, colour_by=colour_by, trails=trails, size=size, legend=legend,
        strip=strip, title=str(title),
    )  # fmt: skip


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option("--step", type=int, help="Recorded step to draw (default: the last).")
@click.option(
    "-o", "--out", "out", type=click.Path(dir_okay=False),
    help="FILE.pdf, .svg (vector) or .png; default RUN-stepS.pdf.",
)  # fmt: skip
@click.option("--colour-by", default="auto", show_default=True, help=COLOUR_HELP)
@click.option("--trails", type=click.IntRange(min=0), default=0,
              help="Frames of past positions drawn behind each robot.")  # fmt: skip
@click.option("--size", type=click.IntRange(min=200), default=800, show_default=True,
              help="Width in pixels (PNG).")  # fmt: skip
@clean_errors
def snapshot(run_file, step, out, colour_by, trails, size):
    """Draw one recorded frame of RUN_FILE as a figure for a paper."""
    renderer = _renderer(run_file, colour_by, trails, size, legend=True, strip=True)
    rec = renderer.rec
    i = rec.n_frames - 1 if step is None else rec.index_of(step)
    for j in range(max(0, i - trails), i):  # the trail leading to the frame
        renderer.draw(j)
    frame = renderer.draw(i)
    shown = int(frame["step"])
    path = Path(out or f"{Path(run_file).with_suffix('')}-step{shown}.pdf")
    try:
        renderer.save(path)
    except ValueError as exc:  # an unknown image format
        raise click.ClickException(f"{path}: {exc}") from None
    finally:
        renderer.close()
    note = "" if step is None or shown == step else f" (the frame at or before {step})"
    click.echo(f"wrote {path}: step {shown}{note}, {rec.n_robots} robots")


@main.command()
@click.argument("run_file", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--out", "out", type=click.Path(dir_okay=False),
    help="FILE.mp4, .webm or .gif; default RUN.mp4.",
)  # fmt: skip
@click.option("--fps", type=click.IntRange(1, 120), default=20, show_default=True)
@click.option("--start", type=int, help="First step (default: the first frame).")
@click.option("--stop", type=int, help="Last step (default: the last frame).")
@click.option("--every", "stride", type=click.IntRange(min=1), default=1,
              show_default=True, help="Use every n-th recorded frame.")  # fmt: skip
@click.option("--colour-by", default="auto", show_default=True, help=COLOUR_HELP)
@click.option("--trails", type=click.IntRange(min=0), default=0,
              help="Frames of past positions drawn behind each robot.")  # fmt: skip
@click.option("--size", type=click.IntRange(min=200), default=720, show_default=True,
              help="Video width in pixels.")  # fmt: skip
@click.option("--quiet", is_flag=True, help="No progress bar.")
@clean_errors
def replay(run_file, out, fps, start, stop, stride, colour_by, trails, size, quiet):
    """Render the recording of RUN_FILE to a video (MP4, WebM or GIF)."""
    path = Path(out or f"{Path(run_file).with_suffix('')}.mp4")
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise click.ClickException(
            f"{path}: a video is .mp4, .webm or .gif (for one frame, use "
            f"swarmkit snapshot)."
        )
    size -= size % 16  # video codecs want even sizes; 16 keeps every codec happy
    renderer = _renderer(run_file, colour_by, trails, size, legend=False, strip=True)
    rec = renderer.rec
    first = 0 if start is None else rec.index_of(start)
    last = rec.n_frames - 1 if stop is None else rec.index_of(stop)
    frames = list(range(first, last + 1, stride))
    try:
        written = _encode(renderer, frames, path, fps, quiet)
    finally:
        renderer.close()
    click.echo(
        f"wrote {path}: {written} frames at {fps} fps, steps "
        f"{int(rec.steps[frames[0]])}-{int(rec.steps[frames[-1]])}"
    )


def _encode(renderer, frames: list[int], path: Path, fps: int, quiet: bool) -> int:
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise click.ClickException(
            "videos need the plot extra: pip install 'swarmkit[plot]'"
        ) from None
    options = {"fps": fps}
    if path.suffix.lower() == ".gif":
        options = {"duration": 1000 / fps, "loop": 0}
    else:
        options["macro_block_size"] = 16
    try:
        writer = imageio.get_writer(path, **options)
    except (OSError, ValueError, RuntimeError) as exc:
        raise click.ClickException(f"{path}: cannot write a video ({exc})") from None
    with writer:
        for i in track(frames, len(frames), "rendering", quiet):
            renderer.draw(i)
            writer.append_data(renderer.rgb())
    return len(frames)
