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

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        _forward(inputs, self._out, *self.kernel(None).args)
        return self._out

    def kernel(self, world) -> Kernel:
        p = self.params
        return Kernel(_forward_robot, (p.bias, p.recurrent, self._prev, self.weights))


@numba.njit(cache=True)
def _forward_robot(n, x, y, bias, recurrent, prev, weights):
    """y = tanh(weights[n] @ [x, 1, prev[n]]) for robot n; prev[n] <- y."""
    n_sensors = x.shape[0]
    n_out = y.shape[0]
    for j in range(n_out):
        w = weights[n, j]
        acc = 0.0
        for i in range(n_sensors):
            acc += x[i] * w[i]
        col = n_sensors
        if bias:
            acc += w[col]
            col += 1
        if recurrent:
            for r in range(n_out):
                acc += prev[n, r] * w[col + r]
        # tanh via exp: same value to ~1e-16, 2-3x faster than libm's tanh
        y[j] = 1.0 - 2.0 / (math.exp(2.0 * acc) + 1.0)
    if recurrent:
        for j in range(n_out):
            prev[n, j] = y[j]


@numba.njit(cache=True)
def _forward(inputs, out, bias, recurrent, prev, weights):
    for n in range(inputs.shape[0]):
        _forward_robot(n, inputs[n], out[n], bias, recurrent, prev, weights)


@hookimpl
def swarmkit_register_components():
    return [RecurrentPerceptron]
