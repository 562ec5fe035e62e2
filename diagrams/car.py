"""The car-like robot's path-following loop of §3.3 as one Diagram.

    truth: CarPlant (linkage error, steering stop) behind the dynamic extension (3.4)
      -> IPS: the marker's pose (x1, x2, x3 with an optional mounting offset the EKF does
         not know) sampled at 100 Hz with clipped Gaussian noise
      -> EKF (`cvdrake.estimation`) on the extended model with the linkage error as a
         state (7 states), at +0.1 ms
      -> the law's state: the estimate with the wheels' angle x4 + b for x4
      -> path-following controller (`cvdrake.controllers.car`), sampled at +0.2 ms
      -> w held -> the extension's integrators -> (v, omega) -> truth.

The EKF predicts each period with the command that is held when it updates; the command
changes 0.2 ms into the period, so the first 2 % of each period ran on the previous one
(a small model error, left in: a real control computer has the same skew).
The EKF's model is the car's: the servo angle x4 with its stop at +-max_steering_deg
(`ExtendedKalmanFilter` stops: a command that pushes the servo past it moves it no
further), the wheels at x4 + b, b the linkage error, an unknown constant the filter
learns. Away from the stop only the wheels' angle x4 + b shows in the measured motion;
at the stop x4 is known and b with it. (A model with the wheels' angle alone cannot hold
the stop: the wheels stop at max_steering_deg + b, at an angle it does not know. Without
the stop, every saturated command would carry the estimate past it.) The controller is
fed the estimate with x4 + b for x4: its model has no linkage. Without an estimator the
controller reads the true extended state (continuously with `period=None`).
The EKF stops the run when its estimate diverges (a servo estimate beyond 85 deg or a
linkage estimate beyond 45 deg; the NIS beyond its bound for 2 s; a covariance that is not
finite or positive definite); the controller where D is singular (v + x5 = 0).

Two engines build the same loop (`build_car_loop(..., engine=)`): "reference", the systems
above wired in a Diagram, and "fast", all of them in one `SampledCarLoop`
(`cvdrake.diagrams.fast_car`), which agrees with it at the sample times to the accuracy of
its RK4 steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, ZeroOrderHold

from cvdrake.controllers.car import car_model, car_path_following
from cvdrake.estimation import ExtendedKalmanFilter
from cvdrake.params import CarParams
from cvdrake.paths import Path
from cvdrake.sensors import IPS_PERIOD, NoiseProfile, PlanarMarker
from cvdrake.diagrams.fast import ENGINES, FastEngineUnavailable, on_engine
from cvdrake.diagrams.fast_car import SampledCarLoop
from cvdrake.diagrams.timeseries import Logs
from cvdrake.diagrams.sensors import noise_block, noise_source

__all__ = ["CarLoop", "build_car_loop", "CAR_STATE_NAMES", "ESTIMATE_NAMES", "ESTIMATE_TO_LAW"]

CAR_STATE_NAMES = ["x1", "x2", "x3", "x4", "x5", "x6"]
ESTIMATE_NAMES = ["x1", "x2", "x3", "x4", "linkage", "x5", "x6"]
"""The EKF's state: the extended car's with the linkage error b [rad] after the servo x4."""
_EKF_STATE_NAMES = ["x1", "x2", "x3 (heading, rad)", "x4 (steering, rad)",
                    "the linkage error (rad)", "x5 (speed offset, m/s)", "x6"]
# the law's state from the estimate: the wheels' angle x4 + b for x4
ESTIMATE_TO_LAW = np.zeros((6, 7))
ESTIMATE_TO_LAW[[0, 1, 2, 3, 4, 5], [0, 1, 2, 3, 5, 6]] = 1.0
ESTIMATE_TO_LAW[3, 4] = 1.0
_EKF_OFFSET, _CONTROL_OFFSET = 1e-4, 2e-4
# The EKF's divergence guard (cvdrake.estimation): the NIS must stay beyond its 99.9 % bound
# for 2 s (200 updates) to count, the time the filter takes to learn a linkage error at the
# stop. The model is singular where the wheels reach 90 deg: a servo estimate beyond 85 deg
# or a linkage estimate beyond 45 deg (as CarPlant's) stops the run.
_NIS_WINDOW = 200
_STEERING_ESTIMATE_LIMIT_DEG = 85.0
_LINKAGE_ESTIMATE_LIMIT_DEG = 45.0
# the prior of the linkage error [deg]: the thesis' robot allows up to 7 deg
_LINKAGE_PRIOR_SIGMA_DEG = 10.0


@dataclass
class CarLoop:
    """The built loop: the Diagram, its parts and how to start it. On the fast engine
    `truth` is the `SampledCarLoop` (its ``state`` port the true state) and `controller`,
    `ekf` are the reference systems it runs (not in the Diagram). `engine`: the engine that
    runs; `engine_note`: why not the one asked for (None: it is)."""

    diagram: object
    truth: object
    controller: object
    ekf: object | None
    path: Path
    speed: float
    engine: str = "reference"
    engine_note: str | None = None

    def set_state(self, context, pose, steering=0.0):
        """Start the truth at `pose` = (x1, x2, x3), the given steering, nominal speed; the
        EKF at the same pose with zero steering and zero linkage error."""
        x0, est = self._start(pose, steering)
        if self.engine == "fast":
            self.truth.set_state(context, x0, est)
            return
        self.truth.GetMyMutableContextFromRoot(context).SetContinuousState(x0)
        if self.ekf is not None:
            self.ekf.set_initial(self.ekf.GetMyMutableContextFromRoot(context), est)

    def kernel_state(self, pose, steering=0.0):
        """The fast kernel's state as `set_state` sets it (the start of a batched run,
        `cvdrake.diagrams.batch`); fast engine only."""
        return self.truth.kernel.initial_state(*self._start(pose, steering))

    def _start(self, pose, steering):
        """(the truth's extended state, the EKF's initial estimate or None)."""
        x0 = np.array([pose[0], pose[1], pose[2], steering, 0.0, 0.0])
        est = np.array([pose[0], pose[1], pose[2], 0.0, 0.0, 0.0, 0.0])
        return x0, est if self.ekf is not None else None


def _ekf(params, speed, noise, substeps, limit_steering):
    """The EKF of the module doc and the IPS noise channels it expects (None without
    noise). Its prior on the servo angle is uniform over the servo's travel."""
    channels = [noise.noise("ips_position")] * 2 + [noise.noise("ips_euler")]
    if noise.enabled:
        r = np.array([c.sigma for c in channels]) ** 2
    else:
        r = np.array([1e-5, 1e-5, np.radians(0.01)]) ** 2
        channels = None
    stop = np.radians(params.max_steering_deg)
    P0 = np.diag([*r, stop ** 2 / 3.0, np.radians(_LINKAGE_PRIOR_SIGMA_DEG) ** 2, 1e-4, 1e-4])
    Q = np.diag([1e-9, 1e-9, 1e-8, 1e-6, 1e-12, 1e-7, 1e-5])
    steering = np.radians(_STEERING_ESTIMATE_LIMIT_DEG)
    linkage = np.radians(_LINKAGE_ESTIMATE_LIMIT_DEG)
    ekf = ExtendedKalmanFilter(
        car_model(params, speed, linkage_state=True), lambda x: x[:3], period=IPS_PERIOD, Q=Q,
        R=np.diag(r), x0=np.zeros(7), P0=P0, angles=(2,), substeps=substeps,
        offset=_EKF_OFFSET, nis_window=_NIS_WINDOW,
        state_bounds={3: (-steering, steering), 4: (-linkage, linkage)},
        stops={3: (1, -stop, stop)} if limit_steering else None,
        state_names=_EKF_STATE_NAMES)
    return ekf, channels


def build_car_loop(path: Path, *, speed=0.3, params: CarParams | None = None,
                   linkage_error_deg=0.0, limit_steering=True, noise: NoiseProfile = None,
                   estimator=True, period=IPS_PERIOD, gains=None, substeps=2,
                   ips_marker_offset=(0.0, 0.0), log_period=0.01, engine="reference"):
    """The loop of the module doc; returns (CarLoop, Logs). `engine`: "reference" (the
    systems above in a Diagram) or "fast" (`cvdrake.diagrams.fast_car.SampledCarLoop`; the
    reference where the fast one cannot run the configuration, the CarLoop's `engine_note`
    saying why: `cvdrake.diagrams.fast.on_engine`)."""
    params = CarParams() if params is None else params
    noise = NoiseProfile() if noise is None else noise
    if estimator and not period:
        raise ValueError("car loop: the EKF needs a sampled controller (period > 0)")
    if engine not in ENGINES:
        raise ValueError(f"car loop: engine must be one of {', '.join(ENGINES)}, got "
                         f"{engine!r}")
    controller = car_path_following(
        path, params=params, speed=speed, gains=gains,
        period=period if period else None, offset=_CONTROL_OFFSET if period else 0.0)
    ekf, channels = (_ekf(params, speed, noise, substeps, limit_steering) if estimator
                     else (None, None))
    linkage = np.radians(linkage_error_deg)
    (loop, logs), _, loop_note = on_engine(
        engine, lambda: _build_fast(path, speed, params, linkage, limit_steering, controller,
                                    ekf, channels, ips_marker_offset, log_period),
        lambda: _build_reference(path, speed, params, linkage, limit_steering, controller,
                                 ekf, channels, ips_marker_offset, log_period))
    loop.engine_note = loop_note
    return loop, logs


def _build_reference(path, speed, params, linkage, limit_steering, controller, ekf,
                     channels, ips_marker_offset, log_period):
    """The reference engine's loop (module doc)."""
    estimator = ekf is not None
    builder = DiagramBuilder()
    truth = builder.AddNamedSystem("car", car_model(
        params, speed, linkage_error=linkage, limit_steering=limit_steering))
    builder.AddNamedSystem("path_following", controller)
    builder.Connect(controller.GetOutputPort("input"), truth.get_input_port(0))
    logs = Logs()
    if estimator:
        pick = builder.AddNamedSystem("ips_marker", PlanarMarker(6, ips_marker_offset))
        builder.Connect(truth.GetOutputPort("state"), pick.get_input_port())
        hold = builder.AddNamedSystem("ips_sample", ZeroOrderHold(IPS_PERIOD, 3))
        builder.Connect(pick.get_output_port(), hold.get_input_port())
        measured = hold.get_output_port()
        if channels is not None:
            adder = builder.AddNamedSystem("ips_noisy", Adder(2, 3))
            builder.Connect(hold.get_output_port(), adder.get_input_port(0))
            builder.Connect(noise_source(builder, "ips", 3, IPS_PERIOD, channels),
                            adder.get_input_port(1))
            measured = adder.get_output_port()
        builder.AddNamedSystem("ekf", ekf)
        builder.Connect(controller.GetOutputPort("input"), ekf.GetInputPort("u"))
        builder.Connect(measured, ekf.GetInputPort("y"))
        law_state = builder.AddNamedSystem("wheels_angle", MatrixGain(ESTIMATE_TO_LAW))
        builder.Connect(ekf.GetOutputPort("estimate"), law_state.get_input_port())
        builder.Connect(law_state.get_output_port(), controller.GetInputPort("state"))
        _log_estimation(builder, logs, ekf.GetOutputPort("estimate"), measured,
                        ekf.GetOutputPort("nis"), log_period)
    else:
        builder.Connect(truth.GetOutputPort("state"), controller.GetInputPort("state"))
    _log_loop(builder, logs, truth.GetOutputPort("state"), controller, log_period)
    diagram = builder.Build()
    diagram.set_name("car path following")
    return CarLoop(diagram, truth, controller, ekf, path, speed), logs


def _build_fast(path, speed, params, linkage, limit_steering, controller, ekf, channels,
                marker_offset, log_period):
    if abs(log_period / IPS_PERIOD - round(log_period / IPS_PERIOD)) > 1e-9 or \
            log_period < IPS_PERIOD - 1e-12:
        raise FastEngineUnavailable(f"the car's fast engine logs at multiples of "
                                    f"{IPS_PERIOD * 1e3:g} ms, not every {log_period:g} s")
    loop = SampledCarLoop(
        car_model(params, speed, linkage_error=linkage), controller, ekf=ekf,
        estimate_to_law=ESTIMATE_TO_LAW if ekf is not None else None,
        marker=PlanarMarker(6, marker_offset),
        steering_limit=np.radians(params.max_steering_deg) if limit_steering else None,
        noise=channels is not None)
    builder = DiagramBuilder()
    builder.AddNamedSystem("car_loop", loop)
    if channels is not None:  # the kernel's blocks of samples, the reference's draws
        kernel = loop.kernel
        builder.Connect(noise_block(builder, "ips", 3, IPS_PERIOD, channels,
                                    kernel.block * kernel.period)[0],
                        loop.GetInputPort("ips_noise"))
    logs = Logs()
    if ekf is not None:
        _log_estimation(builder, logs, loop.GetOutputPort("estimate"),
                        loop.GetOutputPort("measurement"), loop.GetOutputPort("nis"),
                        log_period)
    _log_loop(builder, logs, loop.GetOutputPort("state"), loop, log_period)
    diagram = builder.Build()
    diagram.set_name("car path following (fast engine)")
    return CarLoop(diagram, loop, controller, ekf, path, speed, engine="fast"), logs


def _log_estimation(builder, logs, estimate, measurement, nis, log_period):
    logs.add(builder, "estimate", estimate, ESTIMATE_NAMES, log_period)
    logs.add(builder, "measurement", measurement, ["y1", "y2", "y3"], log_period)
    logs.add(builder, "nis", nis, ["nis"], log_period)


def _log_loop(builder, logs, state, law, log_period):
    """The true state and the law's outputs (`law`: the controller or the fast loop)."""
    logs.add(builder, "state", state, CAR_STATE_NAMES, log_period)
    logs.add(builder, "transformed", law.GetOutputPort("transformed"),
             ["eta1", "eta2", "eta3", "xi1", "xi2", "xi3"], log_period)
    logs.add(builder, "input", law.GetOutputPort("input"), ["u1", "u2"], log_period)
