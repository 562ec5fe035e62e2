"""Batched runs (`cvdrake.diagrams.batch`): run k of a batch is the simulator's run with
run k's seed and start, whatever the batch around it, its order or the threads; a run the
monitor would stop is its own in the batch and leaves the others as they are; a diagram
with dynamics outside the kernel is refused."""

import numpy as np
import pytest

from cvdrake.diagrams.batch import BatchUnavailable, InnerLoopBatch
from cvdrake.diagrams.cascade import build_cascade
from cvdrake.diagrams.runner import resolved_config
from cvdrake.diagrams.simulation import SimulationError, simulate

DURATION = 1.0
FILTERED = {"estimator": "mekf", "noise.gyro_bias": [0.01, -0.02, 0.015],
            "noise.gyro_bias_walk": 1e-4}


def _config(name, overrides=None):
    return resolved_config(name, overrides or {}, DURATION)


def _single(config, seed, x0):
    """The series of the simulator's run (a SimulationError where the monitor stops it)."""
    build = build_cascade(config)
    return simulate(build.diagram, build.logs, DURATION, seed=seed,
                    initialize=lambda context: build.cascade.set_state(context, x0))


def _gap(a: dict, b: dict) -> float:
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name].t, b[name].t) and a[name].columns == b[name].columns
    return max(float(np.max(np.abs(a[n].data - b[n].data))) for n in a)


@pytest.mark.parametrize("name, overrides", [
    ("cascade-tracking-circle", None),  # Table 4.1 noise on the IMU and the IPS
    ("cascade-pathfollow-circle", FILTERED),  # the MEKF, a walking gyro bias
], ids=["tracking", "pathfollow-mekf-bias"])
def test_run_k_of_a_batch_is_the_single_run(name, overrides):
    config = _config(name, overrides)
    build = build_cascade(config)
    batch = InnerLoopBatch(build.diagram, build.logs)
    seeds = [31, 7, 1000]
    starts = np.array([build.x0] * 3)
    starts[1, 9:12] = [2.0, -1.0, 0.5]  # run 1 starts turning
    runs = batch.run(seeds, starts, DURATION, threads=2)
    reordered = batch.run(seeds[::-1], starts[::-1], DURATION, threads=1)
    for k, run in enumerate(runs):
        assert run.clean and run.seed == seeds[k]
        assert len(run.series["state"].t) == 101
        assert _gap(run.series, _single(config, seeds[k], starts[k])) <= 1e-12
        assert _gap(run.series, reordered[2 - k].series) == 0.0
    # the seeds matter: the noise differs from run to run
    assert _gap(runs[0].series, batch.run_one(32, starts[0], DURATION).series) > 1e-6


def test_a_run_the_monitor_stops_is_its_own_in_the_batch():
    config = _config("cascade-tracking-circle")
    build = build_cascade(config)
    batch = InnerLoopBatch(build.diagram, build.logs)
    spinning = build.x0.copy()
    spinning[9] = 1e5  # rad/s: the integration loses the rotation within 10 ms
    runs = batch.run([1, 2, 3], [build.x0, spinning, build.x0], DURATION)
    with pytest.raises(SimulationError) as err:
        _single(config, 2, spinning)
    stop = runs[1].stop
    assert not runs[1].clean
    assert (stop.status, stop.time, stop.reason) == (err.value.status, err.value.time,
                                                     err.value.reason)
    assert "left SO(3)" in stop.reason
    alone = batch.run([1, 3], build.x0, DURATION)
    for run, other in zip((runs[0], runs[2]), alone):
        assert run.clean and _gap(run.series, other.series) == 0.0
    broken = build.x0.copy()
    broken[12] = np.nan  # a sample that comes out non-finite stops the kernel at once
    failed = batch.run_one(4, broken, DURATION)
    assert failed.failed_at == 0.0 and not failed.clean


def test_a_batch_refuses_dynamics_outside_the_kernel():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    reference = build_cascade(_config("cascade-tracking-circle", {"engine": "reference"}))
    with pytest.raises(BatchUnavailable, match="one fast inner loop, the diagram has 0"):
        InnerLoopBatch(reference.diagram, reference.logs)
    build = build_cascade(_config("cascade-tracking-circle"))
    builder = DiagramBuilder()
    builder.AddSystem(build.diagram)
    integrator = builder.AddNamedSystem("integrator", Integrator(1))
    builder.Connect(builder.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
                    integrator.get_input_port())
    with pytest.raises(BatchUnavailable, match="'integrator' has dynamics"):
        InnerLoopBatch(builder.Build(), build.logs)
