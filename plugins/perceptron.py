"""Recurrent perceptron: one tanh layer, bias and output recurrence (thesis §5.3).

Inputs are the sensor readings, then a constant bias input of 1, then the
controller's previous outputs (the "recurrent" inputs). With 8 obstacle and
8 item rays and 2 outputs that is 19 x 2 = 38 weights (notes §1.5). Weight
order is input-major: gene i * n_outputs + j links input i to output j.
Initial weights are drawn on Roborobo's grid randint(0, 9999) / 5000 - 1,
i.e. in [-1, 1) (notes §1.4), or uniformly.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Controller, hookimpl, param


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
        self.weights = np.zeros((n_robots, self.n_inputs, n_outputs))
        self._x = np.zeros((n_robots, self.n_inputs))
        if self.params.bias:
            self._x[:, n_inputs] = 1.0
        self._prev = self._x[:, self.n_inputs - n_outputs :]
        self._out = np.zeros((n_robots, n_outputs))

    def random_genomes(self, n: int) -> np.ndarray:
        shape = (n, self.genome_size)
        if self.params.init == "grid":
            return self.rng.integers(0, 10_000, shape) / 5000.0 - 1.0
        return self.rng.uniform(-1.0, 1.0, shape)

    def load(self, robots: np.ndarray, genomes: np.ndarray) -> None:
        self.weights[robots] = genomes.reshape(-1, self.n_inputs, self.n_outputs)
        if self.params.recurrent:
            self._prev[robots] = 0.0

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        self._x[:, : self.n_sensors] = inputs
        _forward(self._x, self.weights, self._out)
        if self.params.recurrent:
            self._prev[:] = self._out
        return self._out


@numba.njit(cache=True)
def _forward(x, weights, out):
    """out[n] = tanh(x[n] @ weights[n]) for every robot (one fused pass)."""
    n_robots, n_in = x.shape
    n_out = out.shape[1]
    for n in range(n_robots):
        for j in range(n_out):
            acc = 0.0
            for i in range(n_in):
                acc += x[n, i] * weights[n, i, j]
            out[n, j] = np.tanh(acc)


@hookimpl
def swarmkit_register_components():
    return [RecurrentPerceptron]
