"""Batched runs (`cvdrake.diagrams.batch`): run k of a batch is the simulator's run with
run k's seed and start, whatever the batch around it, its order or the threads; a run the
monitor would stop is its own in the batch and leaves the others as they are; a diagram
with dynamics outside the kernel is refused."""

import numpy as np
import pytest

from cvdrake.diagrams.batch import CHECK_BLOCKS, BatchUnavailable, KernelBatch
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
@pytest.mark.slow
def test_run_k_of_a_batch_is_the_single_run(name, overrides):
    config = _config(name, overrides)
    build = build_cascade(config)
    batch = KernelBatch(build.diagram, build.logs)
    seeds = [31, 7, 1000]
    x0 = np.array([build.x0] * 3)
    x0[1, 9:12] = [2.0, -1.0, 0.5]  # run 1 starts turning
    starts = np.array([batch.kernel.initial_state(x) for x in x0])
    runs = batch.run(seeds, starts, DURATION, threads=2)
    reordered = batch.run(seeds[::-1], starts[::-1], DURATION, threads=1)
    for k, run in enumerate(runs):
        assert run.clean and run.seed == seeds[k]
        assert len(run.series["state"].t) == 101
        assert _gap(run.series, _single(config, seeds[k], x0[k])) <= 1e-12
        assert _gap(run.series, reordered[2 - k].series) == 0.0
    # the seeds matter: the noise differs from run to run
    assert _gap(runs[0].series, batch.run_one(32, starts[0], DURATION).series) > 1e-6


def test_a_run_the_monitor_stops_is_its_own_in_the_batch():
    config = _config("cascade-tracking-circle")
    build = build_cascade(config)
    batch = KernelBatch(build.diagram, build.logs)
    spinning = build.x0.copy()
    spinning[9] = 1e5  # rad/s: the integration loses the rotation within 10 ms
    start = batch.kernel.initial_state
    runs = batch.run([1, 2, 3], [start(build.x0), start(spinning), start(build.x0)],
                     DURATION)
    with pytest.raises(SimulationError) as err:
        _single(config, 2, spinning)
    stop = runs[1].stop
    assert not runs[1].clean
    assert (stop.status, stop.time, stop.reason) == (err.value.status, err.value.time,
                                                     err.value.reason)
    assert "left SO(3)" in stop.reason
    # a stopped run ends in its batch within the blocks between two looks at its samples
    long = batch.run_one(2, start(spinning), 5.0)
    assert long.stop == stop and long.series["state"].t[-1] < CHECK_BLOCKS * 0.1
    alone = batch.run([1, 3], start(build.x0), DURATION)
    for run, other in zip((runs[0], runs[2]), alone):
        assert run.clean and _gap(run.series, other.series) == 0.0
    broken = build.x0.copy()
    broken[12] = np.nan  # a sample that comes out non-finite stops the kernel at once
    failed = batch.run_one(4, start(broken), DURATION)
    assert failed.failed_at == 0.0 and not failed.clean


def test_a_batch_refuses_dynamics_outside_the_kernel():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    reference = build_cascade(_config("cascade-tracking-circle", {"engine": "reference"}))
    with pytest.raises(BatchUnavailable, match="one fast kernel, the diagram has 0"):
        KernelBatch(reference.diagram, reference.logs)
    build = build_cascade(_config("cascade-tracking-circle"))
    builder = DiagramBuilder()
    builder.AddSystem(build.diagram)
    integrator = builder.AddNamedSystem("integrator", Integrator(1))
    builder.Connect(builder.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
                    integrator.get_input_port())
    with pytest.raises(BatchUnavailable, match="'integrator' has dynamics"):
        KernelBatch(builder.Build(), build.logs)


def _plan_runs(name, overrides, starts, seeds):
    """Run k of the scenario `name`'s batch plan (its config with `starts[k]`, overrides of
    the batch keys) against the simulator's run of the same config and seed: the largest
    gap over the logged channels, per run, and the runs."""
    from cvdrake.diagrams.scenarios import get_scenario

    scenario = get_scenario(name)
    base = _config(name, overrides)
    plan = scenario.batched(base)
    configs = [_config(name, {**(overrides or {}), **start}) for start in starts]
    runs = plan.batch.run(seeds, [plan.start(c) for c in configs], DURATION,
                          bounds=plan.bounds, threads=2)
    gaps = []
    for config, run in zip(configs, runs):
        out = scenario.simulate(config, seed=run.seed)
        assert plan.measure(config, run.series) == out.metrics
        gaps.append(_gap(run.series, {n: out.series[n] for n in run.series}))
    return gaps, runs


@pytest.mark.parametrize("name, overrides, starts", [
    # the IPS noise through the EKF; off the path, the steering turned
    ("car-circle", None, [{}, {"initial.pose": [1.0, -0.2, 0.5], "initial.steering_deg": 15.0}]),
    # Table 4.1 noise on the IMU, the IPS and the motor speeds, the noisy augmented states
    ("cv-quadrotor-circle", {"noise.profile": "table-4.1", "augmented_noise": True,
                             "measurement": "sensors"},
     [{}, {"initial.position": [1.2, 0.1, -9.9]}]),
    # (6.19) on the satellite from a tumble, IMU noise through the MEKF
    ("attitude-flips", {"noise.profile": "table-4.1", "estimator": "mekf"},
     [{}, {"initial.omega": [1.0, -2.0, 0.5]}]),
], ids=["car-ekf", "chapter-4-noise", "attitude-mekf"])
@pytest.mark.slow
def test_run_k_of_every_family_is_the_single_run(name, overrides, starts):
    gaps, runs = _plan_runs(name, overrides, starts, [11, 4])
    assert all(run.clean for run in runs)
    assert max(gaps) <= 1e-12


@pytest.mark.parametrize("name, broken", [
    ("car-circle", lambda kernel: kernel.initial_state(np.full(6, np.nan), np.zeros(7))),
    ("cv-quadrotor-circle", lambda kernel: kernel.initial_state(np.full(18, np.nan), 10.0)),
], ids=["car", "chapter-4"])
def test_a_sample_that_fails_ends_its_run_in_every_family(name, broken):
    from cvdrake.diagrams.scenarios import get_scenario

    config = _config(name)
    plan = get_scenario(name).batched(config)
    runs = plan.batch.run([1, 2], [plan.start(config), broken(plan.batch.kernel)], DURATION,
                          bounds=plan.bounds)
    assert runs[0].clean and runs[0].series["state"].t[-1] == pytest.approx(DURATION)
    assert runs[1].failed_at == 0.0 and not runs[1].clean
