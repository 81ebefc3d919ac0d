"""The kernel contract and the fused sensing-to-action pass.

A sensor, controller or actuator may declare, besides its NumPy methods,
what it computes for *one* robot: a numba-compiled function and the arrays
and scalars it reads and writes (`Kernel`). The world declares its
sensing the same way, as what runs before the first robot (the grid and
every robot's ray cast). Each step the engine then runs the declared
pieces of the assembled scenario as one compiled pass — the world's
sensing, then for each robot i every kernel sensor, the controller and
every kernel actuator — compiled once per combination of kernels
(`compose`), in a single numba call instead of one call per component.

A component without a kernel keeps its batch method and splits the pass:
a NumPy sensor runs after the pass that cast the rays, a NumPy controller
between two passes, a NumPy actuator in its scenario position. So a
third-party component written in plain NumPy costs only its own calls.

The composed function is written as a small Python module into a cache
folder (``$SWARMKIT_CACHE_DIR/fused``, else ``fused`` under
``$XDG_CACHE_HOME/swarmkit`` or ``~/.cache/swarmkit``) and compiled by
numba with ``cache=True``, so a scenario's combination compiles once per
machine; the module's name hashes the source files of every kernel, so an
edited plugin never reuses stale machine code.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import inspect
import itertools
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import attrs
import numpy as np

from . import numba_cache

#: The stage kinds of a pass, in the order a robot goes through them.
STAGES = ("world", "sensor", "controller", "actuator")


@attrs.frozen
class Kernel:
    """What a component computes for one robot, for the fused pass.

    `function` is a `numba.njit` function defined at module level; the
    engine calls it once per robot and step, with the robot index, its row
    views, then `args` (its Python function is compiled into the pass's
    loop, inlined, so the call itself costs nothing; a function numba
    cannot inline is called instead):

    - world:      ``function(i, *args)`` (the built-in world has none: its
      sensing is all in `before`)
    - sensor:     ``function(i, out, *args)``: `out` is robot i's readings,
      a 1-D view of the sensor's `width` columns of the input array;
    - controller: ``function(i, inputs, outputs, *args)``: robot i's whole
      input row and its output row;
    - actuator:   ``function(i, outputs, *args)``: robot i's outputs for
      this actuator (its `width` columns).

    `args` are the arrays it reads or writes — the world's own arrays
    (`world.ray_first_dist`, `world.command_speed`, ...) or the
    component's — and scalars, fixed when `kernel()` is called (at set-up,
    after a resume and after a scheduled parameter change): arrays must be
    updated in place between those calls; a component that has to replace
    one (to grow it) raises its `kernel_epoch`, and the engine asks for its
    kernel again before the next pass. A kernel must
    compute what the component's batch method computes for that robot (the
    conformance kit compares the two), and must not depend on the order in
    which robots are visited (the kit visits them in reverse, too).

    `before`, if given, is a `numba.njit` function called once per pass,
    before the first robot, as ``before(*before_args)``; the world casts
    every robot's rays there and has no per-robot `function`.

    An item of `args` may itself be a `Kernel` (another component's: a
    strategy's step kernel calls the selection's, say): `function` then
    receives it as two arguments, the kernel's function and the tuple of
    its args, and calls ``f(..., *f_args)``. The fused call passes the
    callee's args one by one and its function by name (`call_args` gives
    the same two for a direct call, at the cost of numba's dispatch).

    `concurrent` declares more than order independence: that robot i's
    call writes only robot i's rows (of its row views and of its args) and
    reads no row that another robot's call writes in the same pass, so the
    calls of different robots may run at the same time. When every
    per-robot kernel of a pass declares it, a swarm of `ROBOT_THREADS_FROM`
    robots or more runs the pass's robots on numba's threads, in chunks of
    `ROBOT_CHUNK`; the results are the same on any number of threads.
    """

    function: Callable | None = None
    args: tuple = ()
    before: Callable | None = None
    before_args: tuple = ()
    concurrent: bool = False

    def call_args(self) -> tuple:
        """`args` with each Kernel among them as (function, its args),
        for calling `function` directly (tests, a Python fallback)."""
        out: list = []
        for a in self.args:
            if isinstance(a, Kernel):
                out += [a.function, a.call_args()]
            else:
                out.append(a)
        return tuple(out)


#: A pass whose per-robot kernels are all `concurrent` runs its robots on
#: numba's threads from this many robots (below, one thread: as for the
#: ray cast, `swarmkit.geometry.CAST_THREADS_FROM`, the rows of a smaller
#: swarm are in the shared cache, and the half another core wrote has to
#: move back to the core that reads it next) ...
ROBOT_THREADS_FROM = 30_000
#: ... in chunks of this many robots, each chunk's robots in index order.
ROBOT_CHUNK = 1_024


@attrs.frozen
class Stage:
    """One piece of a pass: its kind, its input or output columns, its kernel."""

    kind: str
    columns: tuple[int, int]
    kernel: Kernel


def compose(stages: list[Stage], robots: int = 0) -> tuple[Callable, tuple]:
    """The numba function running `stages` for every robot in one loop, and
    the arguments to call it with after ``(n, inputs, outputs)``.

    An array given to several stages is passed once (fewer arguments to
    dispatch each step). The function is compiled once per combination of
    kernels, arities and shared arrays, and shared by every pass with them.
    For a swarm of `robots` (at least `ROBOT_THREADS_FROM`) whose
    per-robot kernels are all `concurrent`, the loop runs on numba's
    threads; a smaller swarm's pass is compiled without them.
    """
    return _composed(stages, steps=False, robots=robots)


#: the whole-swarm stages of fused steps (`compose_steps`), in step order
SWARM_STAGES = ("move", "task", "communication", "strategy")
#: how many arguments come before a swarm stage's args (see `swarmkit.steps`)
SWARM_HEADS = {"move": 1, "task": 2, "communication": 0, "strategy": 4}


def compose_steps(stages: list[Stage], robots: int = 0) -> tuple[Callable, tuple]:
    """A function running up to k whole steps in one call, and the
    arguments to call it with after ``(k, t, active, rewards, n, inputs,
    outputs)``.

    `stages` are a pass's (as for `compose`) followed by one stage of each
    kind in `SWARM_STAGES`, whose kernels are called once per step (see
    `swarmkit.steps`). Each step runs the pass, the move, the task's step
    kernel (rewards into `rewards`), the pairs and the strategy's step
    kernel. The function returns k when all k steps ran; q < k when the
    task's kernel declined step t + q + 1 (its pass and move done, the rest
    left to Python); q + k + 1 when the strategy's did (the task's part
    done too); q + 2k + 1 when the strategy's kernel did step t + q + 1
    with events (it returned `swarmkit.components.STEP_EVENTS`: the step is
    whole, the engine emits its events). `robots` is as for `compose`.
    """
    kinds = tuple(s.kind for s in stages if s.kind in SWARM_STAGES)
    if kinds != SWARM_STAGES or [s.kind for s in stages[-4:]] != list(kinds):
        raise ValueError(f"fused steps end with one stage of each of {SWARM_STAGES}")
    return _composed(stages, steps=True, robots=robots)


def _composed(stages: list[Stage], steps: bool, robots: int
              ) -> tuple[Callable, tuple]:  # fmt: skip
    layout, args = _layout(stages)
    per_robot = [
        s
        for s in stages
        if s.kernel.function is not None and s.kind not in SWARM_STAGES
    ]
    threaded = (
        robots >= ROBOT_THREADS_FROM
        and bool(per_robot)
        and all(s.kernel.concurrent for s in per_robot)
    )
    clock = steps and stage_clock_on()
    if clock:  # the parts' cycle counts: one more argument, the last
        from .cycles import check_supported

        check_supported()
        labels = _clock_labels(stages)
        totals = np.zeros(len(labels), np.int64)
        _CLOCKS.append((labels, totals))
        args = (*args, totals)
    key = tuple(
        (s.kind, s.columns, s.kernel.function, s.kernel.before) for s in stages
    ) + (layout, steps, clock, threaded)
    fn = _COMPOSED.get(key)
    if fn is None:
        fn = _COMPOSED[key] = _compile(stages, layout, len(args), steps, clock,
                                       threaded)  # fmt: skip
    return fn, args


_COMPOSED: dict[tuple, Callable] = {}

#: Set to "1" to have composed steps count the cycles of their parts (a
#: developer's tool: `benchmarks/step_throughput.py --stages`; x86-64 only)
STAGE_CLOCK_VARIABLE = "SWARMKIT_STAGE_CLOCK"
#: every clocked composition: its parts' labels and their cycle totals
_CLOCKS: list[tuple[tuple[str, ...], np.ndarray]] = []


def stage_clock_on() -> bool:
    """Whether compositions of steps made from now on are clocked."""
    return os.environ.get(STAGE_CLOCK_VARIABLE) == "1"


def stage_cycles() -> dict[str, int]:
    """Cycles spent in each part of the clocked steps since the last call
    (summed over compositions by label), then counted from zero again.

    The parts are each world `before` function (the sensing), the loop of
    per-robot kernels, and the move, task, communication and strategy
    kernels. What the engine does in Python between calls is not in them.
    """
    out: dict[str, int] = {}
    for labels, totals in _CLOCKS:
        for label, value in zip(labels, totals.tolist(), strict=True):
            out[label] = out.get(label, 0) + value
        totals[:] = 0
    return out


def _clock_labels(stages: list[Stage]) -> tuple[str, ...]:
    """The clocked parts of fused steps, in the order `_source` times them."""
    labels = [
        f"{s.kind}: {getattr(s.kernel.before, '__name__', 'before')}"
        for s in stages
        if s.kernel.before is not None
    ]
    if any(
        s.kernel.function is not None and s.kind not in SWARM_STAGES for s in stages
    ):
        labels.append("per-robot kernels")
    return (*labels, *SWARM_STAGES)


def _layout(stages: list[Stage]) -> tuple[tuple, tuple]:
    """Per stage, the argument numbers of its args and before_args; and the
    distinct arguments (arrays by identity, anything else each time)."""
    index: dict[int, int] = {}
    args: list = []

    def number(value):
        """An argument's number; for a Kernel, (its function, its numbers)."""
        if isinstance(value, Kernel):
            return (value.function, tuple(number(a) for a in value.args))
        if isinstance(value, np.ndarray) and id(value) in index:
            return index[id(value)]
        args.append(value)
        if isinstance(value, np.ndarray):
            index[id(value)] = len(args) - 1
        return len(args) - 1

    layout = tuple(
        (tuple(number(a) for a in s.kernel.args),
         tuple(number(a) for a in s.kernel.before_args))
        for s in stages
    )  # fmt: skip
    return layout, tuple(args)


def _arguments(own: tuple, prefix: str = "", tuples: list | None = None
               ) -> tuple[list[str], dict[int, Callable]]:  # fmt: skip
    """The call's argument expressions for a stage's layout `own` (``a3``
    for an argument; for a kernel among the args, the tuple of its args,
    ``(a4, a5, )``), and, by its position among the function's parameters
    after the head, the function of each such kernel (bound into a copy of
    the stage's function by `bind`: a function passed as a value would
    stop numba from caching the fused call)."""
    out: list[str] = []
    bound: dict[int, Callable] = {}
    for item in own:
        if isinstance(item, tuple):
            fn, numbers = item
            inner, deeper = _arguments(numbers)
            if deeper:
                raise ValueError("a kernel that another kernel calls takes no kernels")
            bound[len(out) + len(bound)] = fn
            packed = "(" + "".join(f"{x}, " for x in inner) + ")"
            if tuples is not None:  # packed once per call, before the steps
                name = f"{prefix}_{len(tuples)}"
                tuples.append(f"{name} = {packed}")
                packed = name
            out.append(packed)
        else:
            out.append(f"a{item}")
    return out, bound


def bind(fn: Callable, head: int, bound: dict[int, Callable]) -> Callable:
    """A compiled copy of the numba function `fn` whose parameters at
    `head` + each key of `bound` (each the function of a kernel `fn`
    takes) are gone, every use of them calling that key's function
    instead; written to the cache folder like a composed pass (so numba
    caches it), from `fn`'s source and its module's globals."""
    import ast
    import textwrap

    py = getattr(fn, "py_func", fn)
    params = list(inspect.signature(py).parameters)
    renamed = {params[head + j]: f"_callee{j}" for j in bound}
    tree = ast.parse(textwrap.dedent(inspect.getsource(py)))
    node = tree.body[0]
    node.decorator_list = []
    node.args.args = [a for a in node.args.args if a.arg not in renamed]

    class Rename(ast.NodeTransformer):
        def visit_Name(self, n):  # noqa: N802 (ast's naming)
            if n.id in renamed:
                n.id = renamed[n.id]
            return n

    node = Rename().visit(node)
    module, _ = _where(fn)
    callees = {f"_callee{j}": f for j, f in bound.items()}
    where = [_where(f) for f in callees.values()]
    if module is None or any(m is None for m, _ in where):
        raise ValueError(f"{py.__qualname__} and the kernels it calls must be "
                         "numba functions defined at module level")  # fmt: skip
    used = sorted(n for n in py.__code__.co_names if n in py.__globals__)
    lines = ['"""A kernel with its callees bound, by swarmkit.kernels.bind."""',
             "import numba"]  # fmt: skip
    lines += [f"from {module} import {n}" for n in used]
    lines += [f"from {m} import {q} as {name}"
              for name, (m, q) in zip(callees, where, strict=True)]  # fmt: skip
    source = "\n".join(lines) + "\n\n\n@numba.njit(cache=True)\n" + ast.unparse(node)
    return getattr(_load(source + "\n", {"fn": fn, **callees}), node.name)


def _source(stages: list[Stage], layout: tuple, n_args: int, steps: bool,
            clock: bool = False, threaded: bool = False):  # fmt: skip
    """The source of the composed function (the kernels inlined) and of the
    same function calling them, their entry name and the names they use.

    A pass is `fused_pass(n, inputs, outputs, a0, ...)`; fused steps are
    `fused_steps(k, t, active, rewards, n, inputs, outputs, a0, ...)`, the pass in
    a loop over steps followed by the whole-swarm stages."""
    names: dict[str, Callable] = {}
    before: list[str] = []
    calls: list[tuple[str, str]] = []  # (kernel name, its arguments)
    swarm: dict[str, tuple[str, str]] = {}  # kind -> (name, its arguments)
    packs: list[str] = []  # the args tuples of kernels that kernels call
    for k, (stage, (own, pre)) in enumerate(zip(stages, layout, strict=True)):
        if stage.kernel.before is not None:
            names[f"b{k}"] = stage.kernel.before
            given, bound = _arguments(pre)
            if bound:
                raise ValueError("a `before` function takes no kernels")
            before.append(f"b{k}({', '.join(given)})")
        if stage.kernel.function is None:
            continue
        given, bound = _arguments(own, f"p{k}", packs)
        if stage.kind in SWARM_STAGES:  # once per step: called, not inlined
            fn = stage.kernel.function
            if bound:
                fn = bind(fn, SWARM_HEADS[stage.kind], bound)
            names[f"s{k}"] = fn
            swarm[stage.kind] = (f"s{k}", "".join(f", {x}" for x in given))
            continue
        if bound:
            raise ValueError("only a step kernel may take kernels among its args")
        names[f"k{k}"] = stage.kernel.function
        a, b = stage.columns
        head = {
            "world": ["i"],
            "sensor": ["i", f"inputs[i, {a}:{b}]"],
            "controller": ["i", "inputs[i]", "outputs[i]"],
            "actuator": ["i", f"outputs[i, {a}:{b}]"],
        }[stage.kind]
        calls.append((f"k{k}", ", ".join(head + given)))
    params = ["n", "inputs", "outputs", *(f"a{m}" for m in range(n_args))]
    entry = "fused_steps" if steps else "fused_pass"
    parts = itertools.count()  # with a clock: the parts' numbers, anew per function

    def tick(indent: str) -> list[str]:
        """With a clock, the cycles since the last tick into the next part's
        total (the totals are the last argument)."""
        if not clock:
            return []
        return [f"{indent}_c1 = _cycles()",
                f"{indent}a{n_args - 1}[{next(parts)}] += _c1 - _c0",
                f"{indent}_c0 = _c1"]  # fmt: skip

    def one_pass(prefix: str, indent: str) -> list[str]:
        lines = []
        for b in before:
            lines += [indent + b, *tick(indent)]
        if not calls:
            return lines
        if threaded:
            lines.append(f"{indent}{prefix}robots_on_threads({', '.join(params)})")
        else:
            lines.append(indent + "for i in range(n):")
            lines += [f"{indent}    {prefix}{k}({a})" for k, a in calls]
        return lines + tick(indent)

    def on_threads(prefix: str) -> str:
        """The per-robot loop on numba's threads, chunk by chunk."""
        lines = [
            f"def {prefix}robots_on_threads({', '.join(params)}):",
            f"    for chunk in numba.prange((n + {ROBOT_CHUNK - 1}) // {ROBOT_CHUNK}):",
            f"        lo = chunk * {ROBOT_CHUNK}",
            f"        for i in range(lo, min(n, lo + {ROBOT_CHUNK})):",
            *(f"            {prefix}{k}({a})" for k, a in calls),
        ]
        return "".join(line + "\n" for line in lines)

    # every array is borrowed first (`swarmkit.borrowed`): no kernel the
    # call runs counts references to it
    borrowed = ["inputs", "outputs", *params[3:]]

    def function(name: str, prefix: str) -> str:
        nonlocal parts
        parts = itertools.count()
        lines = [f"    {a} = _borrow({a})" for a in borrowed]
        if not steps:
            lines += one_pass(prefix, "    ")
            return f"def {name}({', '.join(params)}):\n" + "".join(
                line + "\n" for line in lines
            )
        (move, m_args), (task, t_args) = swarm["move"], swarm["task"]
        (comm, c_args), (strategy, s_args) = swarm["communication"], swarm["strategy"]
        lines += [f"    {a} = _borrow({a})" for a in ("active", "rewards")]
        lines += [*(f"    {x}" for x in packs), "    for q in range(k):"]
        if clock:
            lines.append("        _c0 = _cycles()")
        lines += one_pass(prefix, "        ")
        lines += [
            f"        {move}(active{m_args})",
            *tick("        "),
            f"        quiet = {task}(active, rewards{t_args})",
            *tick("        "),
            "        if not quiet:",
            "            return q",
            f"        senders, receivers = {comm}({c_args.removeprefix(', ')})",
            *tick("        "),
            f"        done = {strategy}(t + q + 1, rewards, senders, receivers"
            f"{s_args})",
            *tick("        "),
            "        if done == 0:",
            "            return q + k + 1",
            "        if done == 2:",
            "            return q + 2 * k + 1",
            "    return k",
        ]
        head = ", ".join(["k", "t", "active", "rewards", *params])
        return f"def {name}({head}):\n" + "".join(line + "\n" for line in lines)

    # the originals are imported as _k0, _k1, ...; k0, k1, ... are inlined
    inlined, called = function(entry, ""), function(f"{entry}_calls", "_")
    threads = (on_threads(""), on_threads("_")) if threaded else None
    return inlined, called, entry, names, threads


def _compile(stages: list[Stage], layout: tuple, n_args: int, steps: bool,
             clock: bool = False, threaded: bool = False) -> Callable:  # fmt: skip
    # Per-robot kernels are compiled into the loop itself (numba's
    # inline="always"): a call per robot and kernel with row views costs
    # tens of nanoseconds, more than a small kernel's own work. Numba
    # cannot inline every function (literal_unroll, objmode): the same loop
    # with calls is kept for those (`compiled_for`).
    inlined, called, entry, names, threads = _source(
        stages, layout, n_args, steps, clock, threaded
    )
    imports = ["from swarmkit.cycles import cycles as _cycles"] if clock else []
    importable = True
    for name, fn in names.items():
        module, qualname = _where(fn)
        if module is None:
            importable = False
            break
        if name.startswith("k"):
            imports.append(f"from {module} import {qualname} as _{name}")
            imports.append(f"{name} = _inline(_{name})")
        else:
            imports.append(f"from {module} import {qualname} as {name}")

    if not importable:  # e.g. a kernel defined in a function: no disk cache
        import numba

        from .borrowed import borrow

        namespace: dict[str, Any] = {"_borrow": borrow, "numba": numba}
        if clock:
            from .cycles import cycles

            namespace["_cycles"] = cycles
        for name, fn in names.items():
            namespace[name] = _inline(fn) if name.startswith("k") else fn
            namespace[f"_{name}"] = fn
        source = inlined + called + ("".join(threads) if threads else "")
        exec(compile(source, "<swarmkit fused pass>", "exec"), namespace)
        if threads:  # looked up when the entries compile, at their first call
            for name, model in (("", ERROR_MODEL), ("_", "python")):
                name += "robots_on_threads"
                namespace[name] = numba.njit(parallel=True, error_model=model)(
                    namespace[name]
                )
        fn = numba.njit(error_model=ERROR_MODEL)(namespace[entry])
        _CALLS[fn] = numba.njit(namespace[f"{entry}_calls"])
        return fn
    source = (
        '"""A fused pass composed by swarmkit.kernels; regenerated on demand."""\n'
        "import numba\nfrom swarmkit.borrowed import borrow as _borrow\n"
        "from swarmkit.kernels import _inline\n"
        + "\n".join(imports)
        + f"\n\n\n@numba.njit(cache=True, error_model={ERROR_MODEL!r})\n"
        + inlined
        + "\n\n@numba.njit(cache=True)\n"
        + called
    )
    if threads:
        source += (
            f"\n\n@numba.njit(cache=True, parallel=True, error_model={ERROR_MODEL!r})\n"
            + threads[0]
            + "\n\n@numba.njit(cache=True, parallel=True)\n"
            + threads[1]
        )
    module = _load(source, names)
    fn = getattr(module, entry)
    _CALLS[fn] = getattr(module, f"{entry}_calls")
    return fn


#: numba's error model for the composed pass and steps: "numpy" (a float
#: division by zero gives inf or nan, as in NumPy, and an integer `//` or
#: `%` by zero gives 0) rather than "python" (ZeroDivisionError). The
#: result of every other division is the same,
#: but the check and its exception path, inlined from every kernel into
#: the loop over robots, kept LLVM from optimising the loop: ch. 6's
#: 35-input sensor cost 3 times as much inlined as written out by hand.
ERROR_MODEL = "numpy"

#: each composed pass -> the same pass calling its kernels (not inlined)
_CALLS: dict[Callable, Callable] = {}


def _inline(fn: Callable) -> Callable:
    """`fn` compiled to be inlined where it is called (when it is numba's)."""
    import numba

    py = getattr(fn, "py_func", None)
    return fn if py is None else numba.njit(inline="always")(py)


def compiled_for(fn: Callable, call_args: tuple, new: bool = True) -> Callable | None:
    """`fn` (from `compose`) compiled for `call_args` — or, if numba cannot
    inline one of its kernels, the same pass calling them, compiled. With
    `new` False, only what this machine's disk cache already holds: None
    when that would mean compiling (`is_cached`)."""
    calls = _CALLS.get(fn)
    if calls is None:
        return fn
    import numba
    from numba.core.errors import NumbaError

    signature = tuple(numba.typeof(a) for a in call_args)
    marker = _compiled_marker(fn, signature)
    if not new and (marker is None or not marker.exists()):
        return None
    try:
        fn.compile(signature)
        compiled = fn
    except NumbaError:
        calls.compile(signature)
        compiled = calls
    if marker is not None and not marker.exists():
        with contextlib.suppress(OSError):  # a read-only cache: no marker
            marker.touch()
    return compiled


def _compiled_marker(fn: Callable, signature: tuple) -> Path | None:
    """The file saying `fn` was compiled for `signature` into the disk
    cache (beside its generated module), or None for a module that is not
    cached on disk."""
    name = getattr(getattr(fn, "py_func", fn), "__module__", "") or ""
    path = getattr(sys.modules.get(name), "__file__", None)
    if path is None or not name.startswith(_PREFIX):
        return None
    key = hashlib.sha256(repr(signature).encode()).hexdigest()[:16]
    return Path(path).with_suffix(f".{key}.compiled")


def _where(fn: Callable) -> tuple[str | None, str]:
    """(module, name) that imports `fn` back, or (None, "") if none does."""
    py = getattr(fn, "py_func", fn)
    module, qualname = getattr(py, "__module__", None), getattr(py, "__qualname__", "")
    if not module or "." in qualname or "<" in qualname:
        return None, ""
    mod = sys.modules.get(module)
    if mod is None or getattr(mod, qualname, None) is not fn:
        return None, ""
    return module, qualname


#: the start of every composed module's name
_PREFIX = "swarmkit_fused_"


def _fingerprint(source: str, names: dict[str, Callable]) -> str:
    """A hash of the pass and of every file its kernels come from.

    numba's cache does not notice when a function called from a cached one
    changes, so the module's name changes instead: with any kernel's module,
    the compiled modules beside it and swarmkit's (what they may call; see
    `swarmkit.numba_cache`), or numba itself.
    """
    import numba

    h = hashlib.sha256(source.encode())
    h.update(numba.__version__.encode())
    files = set(numba_cache.core_sources())
    folders = set()
    for fn in names.values():
        with contextlib.suppress(TypeError, OSError):
            path = Path(inspect.getfile(getattr(fn, "py_func", fn)))
            files.add(path)
            # a composed pass (steps compose passes) is named by its own
            # hash already; its folder holds every composition ever made,
            # whose number would change the name of this one
            if not path.name.startswith(_PREFIX):
                folders.add(path.parent)
    for folder in folders:
        files.update(numba_cache.compiled_sources(folder))
    for path in sorted(files):
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(str(path).encode())
    return h.hexdigest()[:20]


def cache_dir() -> Path:
    """Where composed passes (and numba's cache of them) are kept."""
    base = os.environ.get("SWARMKIT_CACHE_DIR")
    if base:
        return Path(base) / "fused"
    xdg = os.environ.get("XDG_CACHE_HOME")
    if not xdg:
        try:
            xdg = str(Path.home() / ".cache")
        except RuntimeError:  # no home directory: a shared temporary one
            xdg = tempfile.gettempdir()
    return Path(xdg) / "swarmkit" / "fused"


def _load(source: str, names: dict[str, Callable]):
    name = f"{_PREFIX}{_fingerprint(source, names)}"
    if name in sys.modules:
        return sys.modules[name]
    path = _write(cache_dir(), name, source)
    if path is None:  # no writable cache folder: a private one for this process
        path = _write(Path(tempfile.mkdtemp(prefix="swarmkit-fused-")), name, source)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _write(folder: Path, name: str, source: str) -> Path | None:
    path = folder / f"{name}.py"
    try:
        if path.exists() and path.read_text() == source:
            return path  # keep its mtime: numba's cache index checks it
        folder.mkdir(parents=True, exist_ok=True)
        # written whole then renamed: parallel runs may compose the same pass
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(source)
        os.replace(tmp, path)
        return path
    except OSError:
        return None


def fused_enabled() -> bool:
    """False when ``SWARMKIT_FUSED=0``: every component runs its batch
    method (for comparing the two paths and for debugging a kernel)."""
    return os.environ.get("SWARMKIT_FUSED", "1") != "0"


class ControlStep:
    """One step from sensing to actuator commands, fused where it can be.

    The pieces, in the order a robot needs them — the world's ray cast,
    the sensors (kernel sensors first: sensors are independent of one
    another), the controller, the actuators in scenario order — are
    grouped so that consecutive kernels share one pass and a component
    without a kernel runs its batch method between passes. `role` names
    the component running, for error messages.
    """

    def __init__(self, world, sensors, controller, actuators, inputs, views,
                 out_slices, n_outputs: int):  # fmt: skip
        self.world, self.sensors = world, sensors
        self.controller, self.actuators = controller, actuators
        self.inputs, self.views, self.out_slices = inputs, views, out_slices
        self.n = inputs.shape[0]
        #: the controller's outputs when its kernel writes them
        self.outputs = np.zeros((self.n, n_outputs))
        self.role = "world"
        self.refresh()

    def refresh(self) -> None:
        """Ask every component for its kernel again and regroup the pieces
        (after set-up, a resume and a scheduled parameter change)."""
        fused = fused_enabled()
        world = self.world

        def piece(role, component, kind, columns, batch):
            """(role, name, its stage or None, what runs without a kernel)"""
            k = None
            if fused:  # the world's kernel is its own: no world argument
                k = world.kernel() if kind == "world" else component.kernel(world)
            stage = Stage(kind, columns, k) if k is not None else None
            return role, component.name, stage, batch

        pieces = [piece("world", world, "world", (0, 0), ("sense", None))]
        edges = np.cumsum([0, *(s.width for s in self.sensors)])
        sensed = [
            piece(f"sensors[{i}]", sensor, "sensor",
                  (int(edges[i]), int(edges[i + 1])), ("read", (sensor, self.views[i])))
            for i, sensor in enumerate(self.sensors)
        ]  # fmt: skip
        pieces += sorted(sensed, key=lambda p: p[2] is None)  # stable
        n_out = self.outputs.shape[1]
        pieces.append(piece("controller", self.controller, "controller",
                            (0, n_out), ("forward", None)))  # fmt: skip
        for i, actuator in enumerate(self.actuators):
            s = self.out_slices[i]
            columns = (s.start or 0, n_out if s.stop is None else s.stop)
            pieces.append(piece(f"actuators[{i}]", actuator, "actuator", columns,
                                ("apply", (actuator, s))))  # fmt: skip
        self._plan = []
        stages = None
        for role, what, arg, roles in _group(pieces, self.n):
            if what == "pass":  # compiled now: a kernel numba cannot inline is called
                (fn, args), stages = arg
                call = (self.n, self.inputs, self.outputs, *args)
                arg = (compiled_for(fn, call), args)
            self._plan.append((role, what, arg, roles))
        if len(self._plan) == 1 and self._plan[0][1] == "pass":
            fn, args = self._plan[0][2]
            self.role = self._plan[0][0]
            self._single = (fn, (self.n, self.inputs, self.outputs, *args))
            #: the stages of the step's one pass (None: not one pass), for
            #: fused steps (`swarmkit.steps`)
            self.stages = stages
        else:
            self._single = self.stages = None
        #: the roles in each fused pass, in step order
        self.passes = [roles for _, what, _, roles in self._plan if what == "pass"]
        self._epochs = [
            (c, c.kernel_epoch)
            for c in (self.world, *self.sensors, self.controller, *self.actuators)
        ]

    def _stale(self) -> bool:
        """Whether a component replaced an array its kernel was given."""
        return any(c.kernel_epoch != e for c, e in self._epochs)

    def run(self) -> np.ndarray:
        """The step's sensing, control and actuation; returns the outputs."""
        if self._stale():
            self.refresh()
        if self._single is not None:  # every piece has a kernel: one call
            fn, args = self._single
            fn(*args)
            return self.outputs
        outputs = self.outputs
        for role, what, arg, _ in self._plan:
            self.role = role
            if what == "pass":
                fn, args = arg
                fn(self.n, self.inputs, outputs, *args)
            elif what == "sense":
                self.world.sense()
            elif what == "read":
                sensor, view = arg
                sensor.read(self.world, view)
            elif what == "forward":
                outputs = self.controller.forward(self.inputs)
            else:
                actuator, columns = arg
                actuator.apply(outputs[:, columns], self.world)
        return outputs


def _group(pieces, robots: int) -> list[tuple[str, str, object, list]]:
    """The plan: runs of consecutive kernels become one composed pass (for
    a swarm of `robots`). Entries are (role for errors, what to run, its
    arguments, roles)."""
    plan: list[tuple[str, str, object, list]] = []
    run: list[tuple[str, str, Stage]] = []

    def close():
        if run:
            stages = [stage for _, _, stage in run]
            # a failure inside a pass names every component in it
            names = ", ".join(f"{role} '{name}'" for role, name, _ in run)
            role = f"the fused pass of {names}" if len(run) > 1 else run[0][0]
            plan.append((role, "pass", (compose(stages, robots), stages),
                         [r for r, _, _ in run]))  # fmt: skip
            run.clear()

    for role, name, stage, (what, arg) in pieces:
        if stage is not None:
            run.append((role, name, stage))
        else:
            close()
            plan.append((role, what, arg, [role]))
    close()
    return plan
