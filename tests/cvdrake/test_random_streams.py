"""`cvdrake.random_streams` draws what Drake's Gaussian RandomSource draws, bit for bit:
rows of any size (odd sizes split a polar pair across two updates), several sources
seeded by `SetRandomContext` in the order they were added, and a source through the
Gain and Saturation of a noise block."""

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Gain, LogVectorOutput, RandomSource, Saturation

from cvdrake.random_streams import gaussian_rows, noise_stream, source_seeds

SIGMA = np.array([0.1, 0.5, 1.0, 2.0, 3.0])
BOUND = np.array([1.5, 1.5, np.inf, 1.5, 0.2])


def _diagram():
    """Three plain sources (7, 3 and 600 entries) and a noise block (5), logged at their
    own periods."""
    builder = DiagramBuilder()
    logs = []
    for n, period in ((7, 0.1), (3, 0.01), (600, 0.1)):
        source = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, n, period))
        logs.append((n, LogVectorOutput(source.get_output_port(0), builder, period)))
    source = builder.AddSystem(RandomSource(RandomDistribution.kGaussian, 5, 0.05))
    gain = builder.AddSystem(Gain(SIGMA))
    clip = builder.AddSystem(Saturation(-BOUND, BOUND))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), clip.get_input_port())
    logs.append((5, LogVectorOutput(clip.get_output_port(), builder, 0.05)))
    return builder.Build(), logs


@pytest.mark.parametrize("seed", [0, 7, 2**32 - 1])
def test_streams_equal_drakes_random_sources_bit_for_bit(seed):
    diagram, logs = _diagram()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    simulator.AdvanceTo(1.0)
    seeds = source_seeds(seed, len(logs))
    for (n, log), own in zip(logs, seeds):
        drawn = log.FindLog(context).data().T  # row k logged at k periods: rows 0, 1, ...
        rows = drawn.shape[0]
        assert rows >= 11
        mine = noise_stream(own, SIGMA, BOUND, rows) if n == 5 else gaussian_rows(own, n, rows)
        assert np.array_equal(mine.reshape(rows, n).view(np.int64), drawn.view(np.int64))
    clipped = logs[-1][1].FindLog(context).data()
    assert np.any(np.abs(clipped[4]) == 0.2)  # the bound was met, and held exactly


def test_a_stream_is_the_same_in_any_number_of_rows():
    long = gaussian_rows(11, 3, 40)
    assert np.array_equal(gaussian_rows(11, 3, 7), long[:21])
    assert np.array_equal(gaussian_rows(11, 120, 1), long[:120])
    assert abs(np.mean(long)) < 0.2 and 0.8 < np.std(long) < 1.2
