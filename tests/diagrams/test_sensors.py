import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from cvdrake import so3
from cvdrake.plants import rigid_body_state
from cvdrake.sensors import IMU_PERIOD, IPS_PERIOD, TABLE_4_1, NoiseProfile
from cvdrake.diagrams.simulation import simulate
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.sensors import SENSOR_COLUMNS, add_rigid_body_sensors

TRUE_R = so3.euler_to_rotation([0.1, -0.2, 0.3])
TRUE_STATE = rigid_body_state(R=TRUE_R, Omega=[0.1, 0.2, -0.3], chi=[1.0, 2.0, -3.0],
                              v=[0.4, -0.5, 0.6])
TRUTH = {
    "ips_position": TRUE_STATE[12:15],
    "ips_velocity": TRUE_STATE[15:18],
    "ips_euler": np.array([0.1, -0.2, 0.3]),
    "imu_euler": np.array([0.1, -0.2, 0.3]),
    "imu_rates": TRUE_STATE[9:12],
}
PERIOD = {"ips_position": IPS_PERIOD, "ips_velocity": IPS_PERIOD, "ips_euler": IPS_PERIOD,
          "imu_euler": IMU_PERIOD, "imu_rates": IMU_PERIOD, "imu_attitude": IMU_PERIOD}


def sensor_logs(duration, seed=0, profile=NoiseProfile("table-4.1"), channels=None,
                log_period=None):
    """Sensors of a constant true state, each logged at its own rate (or `log_period`)."""
    builder = DiagramBuilder()
    truth = builder.AddNamedSystem("truth", ConstantVectorSource(TRUE_STATE))
    ports = add_rigid_body_sensors(builder, truth.get_output_port(), profile)
    logs = Logs()
    for name, port in ports.items():
        if channels is None or name in channels:
            logs.add(builder, name, port, SENSOR_COLUMNS[name],
                     period=log_period or PERIOD[name])
    return simulate(builder.Build(), logs, duration, seed=seed)


@pytest.fixture(scope="module")
def long_logs():
    # 10^4 samples at least of every channel: 100 s of the 100 Hz IPS, 10 s of the IMU
    ips = sensor_logs(100.0, channels={"ips_position", "ips_velocity", "ips_euler"})
    imu = sensor_logs(10.0, channels={"imu_euler", "imu_rates", "imu_attitude"})
    return {**ips, **imu}


@pytest.mark.parametrize("channel", list(TRUTH))
@pytest.mark.slow
def test_empirical_sigma_within_5_percent_and_bounds_respected(long_logs, channel):
    s = long_logs[channel]
    err = s.data - TRUTH[channel]
    assert err.shape[0] >= 10_000
    noise = TABLE_4_1[channel]
    sigma = err.std(axis=0)
    assert np.all(np.abs(sigma / noise.sigma - 1.0) < 0.05), sigma / noise.sigma
    assert np.all(np.abs(err.mean(axis=0)) < 4 * noise.sigma / np.sqrt(err.shape[0]))
    assert np.abs(err).max() <= noise.bound * (1 + 1e-12)
    # noise of consecutive samples is independent (no correlation beyond sampling)
    lag1 = np.corrcoef(err[1:, 0], err[:-1, 0])[0, 1]
    assert abs(lag1) < 0.05


def test_measured_attitude_is_a_rotation_and_carries_the_imu_angle_noise(long_logs):
    R_meas = long_logs["imu_attitude"].data.reshape(-1, 3, 3)
    worst = max(so3.orthogonality_error(R) for R in R_meas[::10])
    assert worst <= 1e-12
    assert np.all(np.linalg.det(R_meas) > 0)
    n = np.array([so3.log(TRUE_R.T @ R) for R in R_meas[:2000]])
    euler_noise = long_logs["imu_euler"].data[:2000] - TRUTH["imu_euler"]
    assert np.allclose(n, euler_noise, atol=1e-15)  # R_meas = R exp(hat(n)), same n
    assert abs(n.std() / TABLE_4_1["imu_euler"].sigma - 1) < 0.05


def test_same_seed_identical_logs_different_seed_different_logs():
    a = sensor_logs(0.2, seed=1)
    b = sensor_logs(0.2, seed=1)
    c = sensor_logs(0.2, seed=2)
    for name in a:
        assert np.array_equal(a[name].data, b[name].data)
        assert not np.array_equal(a[name].data, c[name].data)


def test_rates_are_exact_1000_imu_and_100_ips_samples_in_one_second():
    for name, period, expected in [("imu_rates", IMU_PERIOD, 1000),
                                   ("ips_position", IPS_PERIOD, 100)]:
        s = sensor_logs(1.0, channels={name}, log_period=period / 4)[name]
        j = np.round(s.t / (period / 4)).astype(int)
        assert np.allclose(s.t, j * period / 4, atol=1e-12)
        between = (j % 4 != 0) & (s.t < 1.0)  # strictly inside a sample interval
        interval = j[between] // 4
        values = s.data[between]
        samples = []
        for k in np.unique(interval):
            held = values[interval == k]
            assert np.all(held == held[0])  # held constant over [k h, (k+1) h)
            samples.append(held[0])
        samples = np.array(samples)
        assert len(samples) == expected
        assert np.all(np.any(np.diff(samples, axis=0) != 0, axis=1))  # a new sample each time


def test_profiles_none_and_scale():
    none = sensor_logs(0.1, profile=NoiseProfile("none"))
    assert np.allclose(none["ips_position"].data, TRUTH["ips_position"])
    assert np.allclose(none["imu_attitude"].data, TRUE_R.reshape(9))
    doubled = sensor_logs(5.0, profile=NoiseProfile("table-4.1", scale=2.0),
                          channels={"imu_rates"})["imu_rates"]
    ratio = (doubled.data - TRUTH["imu_rates"]).std() / TABLE_4_1["imu_rates"].sigma
    assert abs(ratio - 2.0) < 0.1
    with pytest.raises(ValueError, match="noise profile must be one of"):
        NoiseProfile("loud")
    with pytest.raises(ValueError, match="noise scale"):
        NoiseProfile("table-4.1", scale=-1.0)
