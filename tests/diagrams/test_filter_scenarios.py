"""The attitude filters in the loop: the gyro bias of the sensor model, `estimator` on the
attitude and cascade scenarios (raw IMU, complementary filter, MEKF, truth), and the
short version of `filter-vs-raw`."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.sensors import GyroBias
from cvdrake.diagrams.vehicles import make_vehicle
from cvdrake.plants import rigid_body_state
from cvdrake.sensors import NoiseProfile

BIAS = [0.01, -0.02, 0.015]  # rad/s: about 1 deg/s, a MEMS gyro
NOISY = {"noise.profile": "table-4.1", "noise.gyro_bias": BIAS, "noise.gyro_bias_walk": 1e-4}


def test_the_gyro_reads_the_true_rates_plus_the_bias():
    builder = DiagramBuilder()
    vehicle = builder.AddSystem(make_vehicle("satellite", noise=NoiseProfile(
        "none", gyro_bias=tuple(BIAS))))
    builder.ExportInput(vehicle.GetInputPort("thrust_torque"))
    rates = LogVectorOutput(vehicle.GetOutputPort("imu_rates"), builder, 0.01)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.get_input_port(0).FixValue(context, [0.0, 0.0, 0.0, 0.0])
    vehicle.set_state(context, rigid_body_state())  # at rest: the gyro reads the bias alone
    simulator.AdvanceTo(0.5)
    data = rates.FindLog(context).data().T
    assert np.allclose(data, BIAS, atol=1e-12)


def test_the_bias_walks_with_its_density():
    """Each 1 ms step after t = 0 adds walk sqrt(h) w_m, w_m sample m mod n of the block:
    with the block's samples 1, 2, ..., 10 (times a unit vector) the bias grows by walk
    sqrt(h) times their sum, and the update at t = 0 adds nothing."""
    bias = GyroBias(np.array(BIAS), 1e-2, 1e-3, n=10)
    context = bias.CreateDefaultContext()
    bias.white.FixValue(context, np.repeat(np.arange(10.0), 3))
    for m in range(101):
        context.SetTime(m * 1e-3)
        context.SetDiscreteState(bias.EvalUniquePeriodicDiscreteUpdate(context)
                                 .get_vector().get_value())
    added = sum(m % 10 for m in range(1, 101))
    assert np.allclose(bias.get_output_port(0).Eval(context),
                       np.array(BIAS) + added * 1e-2 * np.sqrt(1e-3), atol=1e-15)


@pytest.mark.parametrize("estimator", ["complementary", "mekf"])
def test_in_the_loop_the_estimate_follows_an_exact_imu_from_the_first_sample(estimator):
    """An exact IMU on a body turning at a constant 2.5 rad/s (the flips reference it
    already follows: no torque): the estimate equals the measurement from t = 0 on, so no
    sample is applied twice and none skipped (one sample too many would be 2.5 mrad)."""
    from cvdrake.diagrams.metrics import estimate_angles

    r = diagrams.run("attitude-flips", {"estimator": estimator, "initial.rotvec": [0, 0, 0],
                                        "initial.omega": [2.5, 0.0, 0.0],
                                        "log_period": 0.001}, duration=0.5)
    assert len(r.series["estimate"].t) == 501
    assert estimate_angles(r.series, "imu_attitude").max() < 1e-12  # the IMU is exact
    assert estimate_angles(r.series).max() < 1e-9


def test_a_gyro_bias_leaves_the_other_noise_sources_draws_as_they_were():
    from pydrake.common import RandomGenerator

    def ips(profile):
        builder = DiagramBuilder()
        vehicle = builder.AddSystem(make_vehicle("quadrotor", noise=profile))
        builder.ExportInput(vehicle.GetInputPort("thrust_torque"))
        log = LogVectorOutput(vehicle.GetOutputPort("ips_position"), builder, 0.01)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        diagram.SetRandomContext(context, RandomGenerator(3))
        diagram.get_input_port(0).FixValue(context, [1.65 * 9.8, 0.0, 0.0, 0.0])
        vehicle.set_state(context, rigid_body_state(chi=[0.0, 0.0, -1.0]))
        simulator.AdvanceTo(0.1)
        return log.FindLog(context).data()

    plain = ips(NoiseProfile("table-4.1"))
    biased = ips(NoiseProfile("table-4.1", gyro_bias=tuple(BIAS)))
    assert np.abs(plain - biased).max() < 1e-6  # the same IPS noise (the motion barely
    # differs in 0.1 s with a 1 deg/s bias: well below the 10 um noise)


def test_the_truth_estimator_reads_what_a_noise_free_imu_reads():
    a = diagrams.run("attitude-stabilization", {"estimator": "truth", **NOISY}, duration=3.0)
    b = diagrams.run("attitude-stabilization", {}, duration=3.0)
    assert a.engine == b.engine == "fast"
    assert np.abs(a.series["state"].data - b.series["state"].data).max() < 1e-12


def test_a_filter_removes_the_bias_the_raw_loop_cannot():
    runs = {e: diagrams.run("attitude-stabilization", {"estimator": e, **NOISY}, duration=8.0)
            for e in ("none", "mekf", "complementary")}
    assert all(r.engine == "fast" and r.engine_note is None for r in runs.values())
    raw = runs["none"].metrics["steady_state_attitude_error"]
    for e in ("mekf", "complementary"):
        m = runs[e].metrics
        assert m["estimation_error_rms"] <= 0.5 * m["measurement_error_rms"], e
        assert m["steady_state_attitude_error"] < 0.2 * raw, e
    assert raw > 0.02  # the biased rates hold the raw loop off by more than 0.02 in Lambda


@pytest.mark.slow
def test_filter_vs_raw_short(tmp_path):
    r = diagrams.run("filter-vs-raw", {"duration": 13.0, "settle_time": 12.0,
                                       "flips_duration": 3.0}, out=str(tmp_path))
    m = r.metrics
    for e in ("complementary", "mekf"):
        assert m[f"demo_{e}_estimation_error_rms"] <= 0.5 * m[f"demo_{e}_measurement_error_rms"]
        assert m[f"demo_{e}_recovery_time"] <= 10.0
        assert m[f"demo_{e}_position_rms_error"] < 0.5 * m["demo_none_position_rms_error"]
    assert m["demo_truth_position_rms_error"] < m["demo_mekf_position_rms_error"]
    assert m["demo_none_recovery_time"] == 13.0  # the raw loop never settles: the bias
    assert (tmp_path / "filter_vs_raw.png").exists() and "replay.html" in r.files


def test_an_unknown_estimator_is_refused_in_one_line():
    with pytest.raises(ConfigError, match="estimator"):
        diagrams.run("cascade-tracking-circle", {"estimator": "kalman"}, duration=1.0)


def test_a_filter_given_to_build_cascade_runs_in_the_fast_engine_s_kernel():
    """A filter passed in (not through the config's `estimator` key) is the one the fast
    inner loop runs, its estimate on the loop's ports; the reference engine wires it as a
    system of its own."""
    from cvdrake.attitude_filters import ComplementaryFilter
    from cvdrake.diagrams.cascade import build_cascade, cascade_defaults

    config = cascade_defaults(1.0)
    given = ComplementaryFilter(k_P=80.0, k_I=20.0)
    build = build_cascade(config, estimator=given)
    assert build.engine == "fast" and build.engine_note is None
    assert build.cascade.vehicle.kernel.estimator is given
    assert {"estimate", "imu_attitude", "imu_truth"} <= {name for name, *_ in build.logs.channels()}
    build = build_cascade({**config, "engine": "reference"}, estimator=given)
    names = [s.get_name() for s in build.diagram.GetSystems()]
    assert build.engine == "reference" and "attitude_filter" in names
