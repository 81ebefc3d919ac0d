"""Recurrent perceptron: one tanh layer, bias and output recurrence (thesis §5.3).

Inputs are the sensor readings, then a constant bias input of 1, then the
controller's previous outputs (the "recurrent" inputs). With 8 obstacle and
8 item rays and 2 outputs that is 19 x 2 = 38 weights (notes §1.5). Weight
order is input-major: gene i * n_outputs + j links input i to output j.
Initial weights are drawn on Roborobo's grid randint(0, 9999) / 5000 - 1,
i.e. in [-1, 1) (notes §1.4), or uniformly.
"""

from __future__ import annotations

import math
from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Controller, Kernel, hookimpl, param


@attrs.frozen
class PerceptronParams:
    """Parameters of `recurrent-perceptron`."""

    bias: bool = param(True, help="add a constant input of 1")
    recurrent: bool = param(True, help="feed the previous outputs back as inputs")
    init: Literal["grid", "uniform"] = param(
        "grid", help="initial weights: Roborobo's 1/5000 grid in [-1, 1) or uniform"
    )


class RecurrentPerceptron(Controller):
    """Single-layer tanh network whose previous outputs are extra inputs."""

    robot_rows = frozenset({"weights", "_out", "_prev"})

    name = "recurrent-perceptron"
    Params = PerceptronParams

    def setup(self, n_robots: int, n_inputs: int, n_outputs: int) -> None:
        self.n_sensors = n_inputs
        self.n_outputs = n_outputs
        extra = int(self.params.bias) + (n_outputs if self.params.recurrent else 0)
        self.n_inputs = n_inputs + extra
        self.genome_size = self.n_inputs * n_outputs
        # stored output-major, (N, out, in), so the kernel's inner loop is
        # contiguous; the genome itself is input-major (see the module doc)
        self.weights = np.zeros((n_robots, n_outputs, self.n_inputs))
        self._out = np.zeros((n_robots, n_outputs))
        self._prev = np.zeros((n_robots, n_outputs))

    @classmethod
    def genome_graph(cls, values, *, inputs=None, outputs=None, params=None):
        """Inputs (the sensors' columns), the bias and the previous outputs
        (recurrent) linked to every output; gene i * n_outputs + j is the
        weight from input i to output j (see the module doc)."""
        import networkx as nx

        if inputs is None or outputs is None:
            raise ValueError(
                "this run file does not record the controller's inputs and "
                "outputs (written by an older swarmkit), so its genome cannot be "
                "laid out"
            )
        p = params if params is not None else PerceptronParams()
        n_out = len(outputs)
        sources = [("input", label) for label in inputs]
        if p.bias:
            sources.append(("bias", "bias"))
        if p.recurrent:
            sources += [("recurrent", f"previous {label}") for label in outputs]
        values = np.asarray(values, float)
        if len(values) != len(sources) * n_out:
            raise ValueError(
                f"{len(values)} weights do not match {len(sources)} inputs x "
                f"{n_out} outputs"
            )
        g = nx.DiGraph()
        for i, (kind, label) in enumerate(sources):
            g.add_node(f"in{i}", kind="input" if kind == "recurrent" else kind,
                       label=label)  # fmt: skip
        for j, label in enumerate(outputs):
            g.add_node(f"out{j}", kind="output", label=label)
        for i, (kind, _) in enumerate(sources):
            for j in range(n_out):
                g.add_edge(f"in{i}", f"out{j}", weight=float(values[i * n_out + j]),
                           enabled=True, recurrent=kind == "recurrent")  # fmt: skip
        return g

    def random_genomes(self, n: int) -> np.ndarray:
        shape = (n, self.genome_size)
        if self.params.init == "grid":
            return self.rng.integers(0, 10_000, shape) / 5000.0 - 1.0
        return self.rng.uniform(-1.0, 1.0, shape)

    def load(self, robots: np.ndarray, genomes: np.ndarray) -> None:
        w = np.asarray(genomes).reshape(-1, self.n_inputs, self.n_outputs)
        self.weights[robots] = w.transpose(0, 2, 1)
        self._prev[robots] = 0.0

    def load_kernel(self) -> Kernel:
        """`load` of one robot: its weights and its recurrent outputs."""
        return Kernel(_load_robot, (self.weights, self._prev))

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        _forward(inputs, self._out, *self.kernel(None).args)
        return self._out

    def kernel(self, world) -> Kernel:
        p = self.params
        return Kernel(
            _forward_robot,
            (p.bias, p.recurrent, self._prev, self.weights),
            concurrent=True,
        )


@numba.njit(cache=True)
def _load_robot(r, genome, weights, prev):
    """Robot r's weights from its genome (inputs-major, as `load`)."""
    n_out, n_in = weights.shape[1], weights.shape[2]
    for i in range(n_in):
        for j in range(n_out):
            weights[r, j, i] = genome[i * n_out + j]
    prev[r, :] = 0.0


@numba.njit(cache=True)
def _forward_robot(n, x, y, bias, recurrent, prev, weights):
    """y = tanh(weights[n] @ [x, 1, prev[n]]) for robot n; prev[n] <- y.

    Outputs are computed two at a time: two independent sums in one loop
    run about twice as fast as one after the other (each sum alone waits
    on its previous addition), and each keeps its own order of additions,
    so the values are the same as one output at a time. Two outputs (a
    differential drive alone) is the common case and is written out: no
    row views, no inner calls (in the fused pass that halves its cost).
    """
    n_out = y.shape[0]
    if n_out == 3:
        _three(n, x, y, bias, recurrent, prev, weights)
        return
    if n_out != 2:
        _forward_any(n, x, y, bias, recurrent, prev, weights)
        return
    m = x.shape[0]
    a0 = 0.0
    a1 = 0.0
    for i in range(m):
        a0 += x[i] * weights[n, 0, i]
        a1 += x[i] * weights[n, 1, i]
    col = m
    if bias:
        a0 += weights[n, 0, col]
        a1 += weights[n, 1, col]
        col += 1
    if recurrent:
        for r in range(2):
            a0 += prev[n, r] * weights[n, 0, col + r]
            a1 += prev[n, r] * weights[n, 1, col + r]
    # tanh via exp: same value to ~1e-16, 2-3x faster than libm's tanh
    o0 = 1.0 - 2.0 / (math.exp(2.0 * a0) + 1.0)
    o1 = 1.0 - 2.0 / (math.exp(2.0 * a1) + 1.0)
    y[0] = o0
    y[1] = o1
    if recurrent:
        prev[n, 0] = o0
        prev[n, 1] = o1


@numba.njit(cache=True)
def _three(n, x, y, bias, recurrent, prev, weights):
    """`_forward_robot` for three outputs (a drive and an LED), written out.

    The same shape as the two-output case on purpose: one written-out body
    for both (a third sum repeating the second) made the two-output case,
    the hot one, 1.5-2x slower in the fused pass (measured), and this one
    is a call of its own for the same reason.
    """
    m = x.shape[0]
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for i in range(m):
        xi = x[i]
        a0 += xi * weights[n, 0, i]
        a1 += xi * weights[n, 1, i]
        a2 += xi * weights[n, 2, i]
    col = m
    if bias:
        a0 += weights[n, 0, col]
        a1 += weights[n, 1, col]
        a2 += weights[n, 2, col]
        col += 1
    if recurrent:
        for r in range(3):
            a0 += prev[n, r] * weights[n, 0, col + r]
            a1 += prev[n, r] * weights[n, 1, col + r]
            a2 += prev[n, r] * weights[n, 2, col + r]
    o0 = _tanh(a0)
    o1 = _tanh(a1)
    o2 = _tanh(a2)
    y[0] = o0
    y[1] = o1
    y[2] = o2
    if recurrent:
        prev[n, 0] = o0
        prev[n, 1] = o1
        prev[n, 2] = o2


@numba.njit(cache=True)
def _forward_any(n, x, y, bias, recurrent, prev, weights):
    n_out = y.shape[0]
    for j in range(0, n_out - 1, 2):
        y[j], y[j + 1] = _pair(x, weights[n, j], weights[n, j + 1], bias,
                               recurrent, prev[n])  # fmt: skip
    if n_out % 2:
        y[n_out - 1] = _single(x, weights[n, n_out - 1], bias, recurrent, prev[n])
    if recurrent:
        for j in range(n_out):
            prev[n, j] = y[j]


@numba.njit(cache=True, inline="always")
def _tanh(a):
    # via exp: same value to ~1e-16, 2-3x faster than libm's tanh
    return 1.0 - 2.0 / (math.exp(2.0 * a) + 1.0)


@numba.njit(cache=True, inline="always")
def _pair(x, w0, w1, bias, recurrent, prev):
    a0 = 0.0
    a1 = 0.0
    for i in range(x.shape[0]):
        a0 += x[i] * w0[i]
        a1 += x[i] * w1[i]
    col = x.shape[0]
    if bias:
        a0 += w0[col]
        a1 += w1[col]
        col += 1
    if recurrent:
        for r in range(prev.shape[0]):
            a0 += prev[r] * w0[col + r]
            a1 += prev[r] * w1[col + r]
    return _tanh(a0), _tanh(a1)


@numba.njit(cache=True, inline="always")
def _single(x, w, bias, recurrent, prev):
    acc = 0.0
    for i in range(x.shape[0]):
        acc += x[i] * w[i]
    col = x.shape[0]
    if bias:
        acc += w[col]
        col += 1
    if recurrent:
        for r in range(prev.shape[0]):
            acc += prev[r] * w[col + r]
    return _tanh(acc)


@numba.njit(cache=True)
def _forward(inputs, out, bias, recurrent, prev, weights):
    for n in range(inputs.shape[0]):
        _forward_robot(n, inputs[n], out[n], bias, recurrent, prev, weights)


@hookimpl
def swarmkit_register_components():
    return [RecurrentPerceptron]
