"""The plugin contract: every hook swarmkit calls, one docstring each.

Plugins implement these with `@swarmkit.hookimpl` in a module (or on an
object registered for one run). Hooks are always called with keyword
arguments; an implementation may accept any subset of the parameters.
No hook is called per robot: registration hooks fire once per plugin
manager, run events once per run, per sample or per step that has events.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("swarmkit")


@hookspec
def swarmkit_register_components():
    """Register component classes (worlds, sensors, strategies, ...).

    Called once when a plugin manager is built, in plugin load order
    (built-ins, then entry points, then modules a scenario names).

    :return: a list of component classes; each has `kind` (a key of
        `swarmkit.components.KINDS`), a `name` unique within its kind, and a
        `Params` attrs class. A name registered twice in one kind is an
        error that names both plugins.

    Calling mode: all implementations, results concatenated.
    """


@hookspec
def swarmkit_run_start(run):
    """A run is about to take its first step.

    :param run: the `swarmkit.engine.Run`: resolved scenario, world, the
        components, the output path, the seed.

    Fires once per run, after every component is set up and the founders'
    births were reported. Observers open files or progress displays here.
    A resumed run fires it again with `run.resumed_from` set to the step it
    resumed from (None for a run that starts at step 0); the founders and
    everything up to that step are already in the run file then.
    """


@hookspec
def swarmkit_sample(run, step, measures):
    """The run reached a sampling point (every `sample_every` steps).

    :param run: the running `Run`.
    :param step: number of steps completed so far.
    :param measures: dict of name -> float for this sample (the task's
        `sample()` plus the engine's own, e.g. `active_robots`).

    Fires every `scenario.sample_every` steps and at the last step.
    """


@hookspec
def swarmkit_births(run, births):
    """New genomes were born.

    :param run: the running `Run`.
    :param births: a `swarmkit.components.Births` (ids, robots, parents,
        genomes, step); founders are reported with no parents before
        `swarmkit_run_start`.

    Fires once per step in which at least one genome was born, with
    `run.step` at that step. An observer whose class sets
    `accepts_deferred_events = True` (it records what the event carries
    and reads nothing else of the run) may get it after the fused call
    that did the step, the world some steps on (`Run.defer_events`); one
    that also sets `accepts_event_batches = True` (and reads each row's
    step from `births.steps` when it is not None) may get one event for
    all the call's births, `births.step` the last (`Run.batch_events`).
    """


@hookspec
def swarmkit_evaluations(run, evaluations):
    """Some robots finished an evaluation (a generation).

    :param run: the running `Run`.
    :param evaluations: a `swarmkit.components.Evaluations` (robots, their
        0-based generation, genome ids, fitness, step).

    Fires once per step in which at least one evaluation ended, with
    `run.step` at that step (later for an observer that accepts deferred
    events, and once per fused call, rows' steps in `evaluations.steps`,
    for one that takes batches: see `swarmkit_births`).
    """


@hookspec
def swarmkit_schedule(run, step, changes):
    """Scheduled parameter changes (`[[schedule]]`) took effect.

    :param run: the running `Run`.
    :param step: steps completed; the changes hold from the next step on.
    :param changes: dict of dotted scenario key -> new value (as written).

    Fires once per step in which at least one scheduled change fired.
    """


@hookspec
def swarmkit_checkpoint(run, step):
    """A checkpoint is due: the run's state is consistent at the end of `step`.

    :param run: the running `Run`; `run.checkpoint_state()` is the whole
        simulation state (engine counters and every component's
        `checkpoint_state()`).
    :param step: steps completed.

    Fires every `scenario.checkpoint_every` steps (not after the last step)
    and when the run stops on Ctrl-C, SIGTERM or SIGHUP. The run store
    writes the checkpoint file here; another observer may flush its own
    output so that it matches the checkpoint.
    """


@hookspec
def swarmkit_run_end(run, status, error):
    """The run ended.

    :param run: the `Run`.
    :param status: "complete", "failed" or "interrupted".
    :param error: None, or a one-line description ("component: message")
        of what made the run fail.

    Fires exactly once per run that fired `swarmkit_run_start`, also when a
    component raised or the user pressed Ctrl-C. Observers must close files
    here; an observer that raises here does not stop the others.
    """
