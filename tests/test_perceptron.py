"""The recurrent perceptron of thesis §5.3 (notes §1.5): 38 weights."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarmkit import testing
from swarmkit_plugins.perceptron import PerceptronParams, RecurrentPerceptron


def test_chapter_five_layout_has_38_weights():
    run = testing.build_run(testing.small_scenario())  # 8 obstacle + 8 item rays
    assert run._inputs.shape[1] == 16
    assert [a.width for a in run.actuators] == [2]
    assert run.controller.n_inputs == 19  # 16 sensors + bias + 2 recurrent
    assert run.controller.genome_size == 38


def reference(genome, inputs_seq, n_out=2):
    """Straightforward per-robot evaluation, input-major genome order."""
    n_in = len(genome) // n_out
    w = genome.reshape(n_in, n_out)  # w[i, j] = genome[i * n_out + j]
    prev = np.zeros(n_out)
    outs = []
    for x in inputs_seq:
        prev = np.tanh(np.concatenate([x, [1.0], prev]) @ w)
        outs.append(prev)
    return np.array(outs)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 4).flatmap(
        lambda n_out: st.tuples(
            st.just(n_out),
            hnp.arrays(
                np.float64, (3, (16 + 1 + n_out) * n_out), elements=st.floats(-5, 5)
            ),
        )
    ),  # fmt: skip
    hnp.arrays(np.float64, (4, 3, 16), elements=st.floats(0, 1)),
)
def test_batched_forward_equals_per_robot_reference(layout, inputs):
    # two outputs take a written-out path, any other count the general one
    n_out, genomes = layout
    net = RecurrentPerceptron(PerceptronParams(), np.random.default_rng(0))
    net.setup(3, 16, n_out)
    net.load(np.arange(3), genomes)
    batched = np.array([net.forward(x).copy() for x in inputs])  # (steps, robots, out)
    for r in range(3):
        np.testing.assert_allclose(
            batched[:, r], reference(genomes[r], inputs[:, r], n_out), atol=1e-12
        )


def test_genome_order_is_input_major():
    net = RecurrentPerceptron(
        PerceptronParams(recurrent=False), np.random.default_rng(0)
    )
    net.setup(1, 2, 2)  # inputs: x0, x1, bias
    genome = np.zeros(6)
    genome[1 * 2 + 0] = 0.5  # input 1 -> output 0
    net.load(np.array([0]), genome[None])
    out = net.forward(np.array([[0.0, 1.0]]))
    np.testing.assert_allclose(out, [[np.tanh(0.5), 0.0]])


def test_new_genome_resets_the_recurrent_inputs():
    net = RecurrentPerceptron(PerceptronParams(), np.random.default_rng(0))
    net.setup(1, 1, 2)
    g = np.full((1, 8), 0.3)
    net.load(np.array([0]), g)
    first = net.forward(np.ones((1, 1))).copy()
    net.forward(np.ones((1, 1)))
    net.load(np.array([0]), g)
    np.testing.assert_allclose(net.forward(np.ones((1, 1))), first)


def test_initial_weights_are_on_the_roborobo_grid():
    net = RecurrentPerceptron(PerceptronParams(), np.random.default_rng(0))
    net.setup(5, 16, 2)
    g = net.random_genomes(1000)
    assert g.shape == (1000, 38) and g.min() >= -1 and g.max() < 1
    np.testing.assert_allclose((g + 1) * 5000, np.round((g + 1) * 5000), atol=1e-6)
