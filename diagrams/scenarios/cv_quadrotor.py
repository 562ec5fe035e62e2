"""`cv-quadrotor-circle` (§4.6): the quadrotor block (pwm map (2.9), first-order motors,
pwm cap 160) on the unit circle 10 m up at 1 m/s, its states from the IMU (angles, rates,
1 kHz) and the IPS (position, velocity, 100 Hz): `--set noise.profile=none` (§4.6.1, the
default) or `table-4.1` (§4.6.2), and `--set augmented_noise=true` (§4.6.3: the law reads
zeta from the thrust sensor, thrust from the measured motor speeds and its backward
difference, instead of its own integrators). `--set measurement=state` feeds the true
state instead of the sensors; `model_error` as for the spline (exact by default);
`rotors.motor_time_constant` [s] (0.02; 0: static motors); `body` the quadrotor's.

Its keys and metrics: `cvdrake.diagrams.cv_runs`.
"""

from __future__ import annotations

from cvdrake.diagrams.scenario import Scenario, register
from cvdrake.diagrams.scene import Scene, curve_of_path, rigid_body_body
from cvdrake.diagrams.cv_runs import (
    CV_LIMITS,
    QUADROTOR_RANGES,
    cv_batched,
    level_circle,
    quadrotor_case,
    quadrotor_defaults,
    quadrotor_feasibility,
    quadrotor_setup,
    quadrotor_setup_metrics,
    run_quadrotor,
)


def _quadrotor_scene(config, series):
    case, figs = quadrotor_case(config)
    return Scene([rigid_body_body(series, "state", "quadrotor", "quadrotor")],
                 [curve_of_path(level_circle(config))],
                 caption=f"{case}, the path (cf. Figure 4.{figs[0]})")


register(Scenario(
    name="cv-quadrotor-circle",
    summary="§4.6: the quadrotor block (pwm map, motors, cap 160) on the unit circle 10 m "
            "up under (4.23); sensor noise and noisy augmented states on request",
    defaults=quadrotor_defaults(), simulate=run_quadrotor,
    ranges=QUADROTOR_RANGES, metric_limits=CV_LIMITS, scene=_quadrotor_scene,
    thesis="§4.6, Figures 4.3-4.11", batched=cv_batched(quadrotor_setup, quadrotor_setup_metrics,
                                                     quadrotor_feasibility),
    batch_keys=("initial.position",)))
