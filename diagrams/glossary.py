"""What every scenario config key and metric means, with its unit: the one home of these
definitions (the docs' scenario pages read them; `tests/test_docs.py` checks that every key
of every registered scenario and every metric of the rendered runs has an entry).

`key_doc(dotted_key)` and `metric_doc(name, scenario)` give (unit, meaning); a metric's
name may carry a run prefix (`exact_`, `printed_`, `run<k>_`, `tracking_`, `pathfollow_`, a
vehicle's name, `cascade_`, `cv_`, `cv_augmented_`, `demo_<estimator>_`,
`flips_<estimator>_`: `run_prefix()`) that names which of a scenario's runs it measures.
"""

from __future__ import annotations

import re

__all__ = ["CONFIG_KEYS", "METRICS", "SCENARIO_METRICS", "run_prefix", "key_doc",
           "metric_doc"]

_LAMBDA = "Lambda = ||I - R_d^T R||_F"

CONFIG_KEYS = {
    # every scenario
    "duration": ("s", "simulated time"),
    "log_period": ("s", "period of the logged series (and of the replay's frames, at most "
                        "60 per second)"),
    "replay": ("", "write replay.html with the run's files"),
    "integrator.scheme": ("", "Drake integrator (runge_kutta3, runge_kutta5, ...)"),
    "integrator.accuracy": ("", "the integrator's target accuracy (error-controlled schemes)"),
    "integrator.max_step": ("s", "the integrator's largest step"),
    "engine": ("", "fast (float-only kernels, one event per sample block) or reference "
                   "(the scalar-generic systems)"),
    "plant": ("", "compiled (the continuous part as one C++-evaluated system) or python"),
    "settle_time": ("s", "metrics named steady-state or after settling use t >= this"),
    "noise.profile": ("", "sensor noise: none, or table-4.1 (every source of Table 4.1 at "
                          "its own rate)"),
    "noise.scale": ("", "multiplies every noise standard deviation and bound"),
    "noise.gyro_bias": ("rad/s", "the gyro's bias at t = 0 per axis (beyond Table 4.1)"),
    "noise.gyro_bias_walk": ("rad/s/sqrt(s)", "density of the gyro bias's random walk"),
    "estimator": ("", "what the law reads. Attitude and cascade scenarios: none (the raw "
                      "IMU), complementary or mekf (an attitude filter on SO(3) with bias "
                      "estimation), truth (the true attitude and rates at the IMU's "
                      "instants). Car scenarios: ekf (the EKF's estimate) or none (the true "
                      "state)"),
    "seeds": ("", "noise seeds per law: runs use seed, seed + 1, ..."),
    "filter.k_P": ("1/s", "the complementary filter's attitude gain"),
    "filter.k_I": ("1/s^2", "the complementary filter's bias gain"),
    "flips_duration": ("s", "simulated time of the flips runs"),
    "fro.function": ("", "the example of F_R,Omega (§8.2.1, 1 to 5) whose g = vee(f) the law "
                         "drives to 0 by g' = -K g"),
    "fro.K": ("1/s", "the rate of g' = -K g"),
    "fro.a": ("", "the constant a of example 4"),
    "fro.rate_hz": ("Hz", "rate of the sampled law"),
    "vehicle": ("", "the vehicle block (`cvdrake.vehicles.vehicle_names()`)"),
    "body.m": ("kg", "mass"),
    "body.J": ("kg m^2", "inertia (a number, a diagonal or a 3 x 3 matrix)"),
    "body.g": ("m/s^2", "gravity (along +z, z down)"),
    "body.k_t": ("N s/m", "translational drag (5.2)"),
    "body.k_r": ("N m s/rad", "rotational drag (5.2)"),
    "vehicle_params": ("", "the vehicle's own parameters, named as in its parameter class "
                           "(`cvdrake.params`)"),
    "initial.position": ("m", "start position (x, y, z), z down"),
    "initial.velocity": ("m/s", "start velocity"),
    "initial.rotvec": ("rad", "start attitude as a rotation vector (for a cascade: turning "
                              "the heading the outer loop asks for at t = 0)"),
    "initial.euler_deg": ("deg", "start attitude as z-y-x Euler angles (phi, theta, psi)"),
    "initial.omega": ("rad/s", "start body rates"),
    "initial.pose": ("m, m, rad", "the car's start (x1, x2, heading)"),
    "initial.steering_deg": ("deg", "the car's start steering angle"),
    "initial.spin": ("", "rest, or steady: the failed-rotor quadrotor starts at its "
                         "steady yaw rate"),
    # attitude loop (chapter 6)
    "attitude.law": ("", "the attitude law: 6.19, 6.23 or exact (the exact class-C_R law)"),
    "attitude.error_function": ("", "the error function of the family F_R (§6.4)"),
    "attitude.K1": ("1/s^2", "attitude gain K1 (a number, a diagonal or a 3 x 3 matrix)"),
    "attitude.K2": ("1/s", "rate gain K2"),
    "attitude.rate_hz": ("Hz", "rate of the sampled attitude law"),
    "thrust_fraction": ("", "thrust as a fraction of the weight (attitude-only runs)"),
    "reference.kind": ("", "attitude reference: constant, sinusoid or flips"),
    "reference.axis": ("", "axis of the reference's rotation"),
    "reference.amplitude_deg": ("deg", "amplitude of the sinusoid reference"),
    "reference.frequency": ("rad/s", "angular frequency of the sinusoid reference"),
    "reference.rate": ("rad/s", "rate of the flips reference"),
    # cascade (chapter 7)
    "mixer": ("", "priority (attitude first inside the rotor limits) or clip"),
    "position.type": ("", "outer loop: tracking (7.5) or pathfollow (§7.2)"),
    "position.k_x": ("1/s^2", "outer-loop position gain"),
    "position.k_v": ("1/s", "outer-loop velocity gain"),
    "position.omega_terms": ("", "feed the desired body rates Omega_d (and their derivative) "
                                 "to the inner loop"),
    "position.heading_mode": ("", "heading: fixed, or along the velocity"),
    "trajectory.kind": ("", "the reference: hover, circle, line, figure-eight or sinusoid"),
    "trajectory.center": ("m", "its center (x, y, z), z down"),
    "trajectory.radius": ("m", "the circle's radius"),
    "trajectory.size": ("m", "the figure-eight's size"),
    "trajectory.direction": ("", "the line's direction"),
    "trajectory.amplitude": ("m", "the sinusoid's amplitude"),
    "trajectory.wavenumber": ("1/m", "the sinusoid's wavenumber"),
    "trajectory.speed": ("m/s", "speed along the reference"),
    "trajectory.phase": ("rad", "start angle on the circle or figure-eight"),
    "trajectory.ramp_time": ("s", "time to ramp the speed up"),
    "trajectory.hold_time": ("s", "time held at the start before moving"),
    "plant_scale.m": ("", "the flown plant's mass over the controllers' model's"),
    "plant_scale.J": ("", "the flown plant's inertia over the model's (S J S)"),
    # chapters 3-5
    "speed": ("m/s", "desired speed along the path"),
    "path.kind": ("", "the car's path: circle, line or sinusoid"),
    "path.radius": ("m", "the circle's radius"),
    "path.center": ("m", "the circle's center (x, y for the car; x, y, z for the level circle)"),
    "path.direction": ("", "the line's direction"),
    "path.amplitude": ("m", "the sinusoid's amplitude"),
    "path.wavenumber": ("1/m", "the sinusoid's wavenumber"),
    "path.domain": ("", "the path parameter's interval [lo, hi]"),
    "path.coefficients": ("", "the spline's polynomial coefficients (§4.5)"),
    "path.height": ("m", "the path's z (z down)"),
    "controller.period": ("s", "period of the sampled law (0: continuous)"),
    "controller.k_transversal": ("", "transversal gains (characteristic polynomial, low "
                                     "order first)"),
    "controller.k_tangential": ("", "tangential gains"),
    "controller.k_yaw": ("", "yaw gains"),
    "ekf.substeps": ("", "EKF prediction substeps per IPS sample"),
    "linkage_error_deg": ("deg", "the car's wheels stand this far off the steering command "
                                 "(§3.3.1)"),
    "ips_marker_offset": ("m", "offset of the IPS marker from the rear axle"),
    "steering_limit": ("", "saturate the steering at +-27 deg"),
    "speed_profile.times": ("s", "times of the speed profile's steps"),
    "speed_profile.speeds": ("m/s", "the speeds from those times on"),
    "yaw": ("rad", "the desired yaw (a constant)"),
    "yaw.kind": ("", "the yaw reference: sine or constant"),
    "yaw.amplitude": ("rad", "its amplitude"),
    "yaw.frequency": ("rad/s", "its angular frequency"),
    "model_error.mass_scale": ("", "the true mass over the controller's model's"),
    "model_error.inertia_scale": ("", "the true inertia over the model's, per axis"),
    "measurement": ("", "the law's input: sensors (IMU and IPS) or state (the truth)"),
    "augmented_noise": ("", "the thrust states zeta from the noisy thrust sensor instead of "
                            "the law's own integrators"),
    "motor_time_constant": ("s", "first-order motor lag"),
    "actuators": ("", "ideal (thrust and torques as commanded) or rotors (pwm map, motors, "
                      "limits)"),
    "rotors.reversible": ("", "rotors that push both ways (pwm in [-cap, cap])"),
    "rotors.motor_time_constant": ("s", "first-order motor lag"),
    "rotors.l": ("m", "arm length, rotor to centre (2.8); also the law's input map"),
    "rotors.d": ("m", "yaw torque per newton of rotor thrust (2.8); also the law's input map"),
    "rotors.pwm_offset_kgf": ("kgf", "the offset a of the pwm map f = a + b pwm^2 (2.9)"),
    "rotors.pwm_gain_kgf": ("kgf", "the gain b of the pwm map f = a + b pwm^2 (2.9)"),
    "rotors.pwm_max": ("", "the largest pwm value of the electronics"),
    "rotors.pwm_cap": ("", "the pwm limit the motors are held to (at most pwm_max)"),
    "rotors.motor_speed_per_pwm": ("rad/s", "steady motor speed per pwm unit"),
    "mass": ("kg", "the quadrotor's mass"),
    "drag.k_t": ("N s/m", "translational drag (5.2)"),
    "drag.k_r": ("N m s/rad", "rotational drag (5.2)"),
    "failure.time": ("s", "when the rotor fails"),
    "detector.threshold": ("rad/s", "motor-speed residual that counts as a failure"),
    "detector.persistence": ("", "consecutive samples over the threshold to declare it"),
    "detector.latency": ("s", "extra delay before the switch to the three-rotor law"),
    "recovery_radius": ("m", "back within this distance of the path counts as recovered"),
}

_RUNS = (r"(demo|flips)_(none|complementary|mekf|truth)_", r"exact_", r"printed_", r"run\d+_",
         r"tracking_", r"pathfollow_", r"cv_augmented_", r"cascade_", r"cv_")


def run_prefix() -> re.Pattern:
    """The prefixes that name one of a scenario's runs, the registered vehicles' names
    (`cv-other-vehicles`) among them."""
    from cvdrake.vehicles import vehicle_names

    vehicles = [re.escape(v) + "_" for v in sorted(vehicle_names(), key=len, reverse=True)]
    return re.compile("^(" + "|".join(list(_RUNS) + vehicles) + ")")

_CHANNEL = r"(ips_position|ips_velocity|ips_euler|imu_euler|imu_rates)"

METRICS = [
    # attitude (chapter 6)
    (r"initial_attitude_error", "", f"{_LAMBDA} at the start"),
    (r"final_attitude_error", "", f"{_LAMBDA} at the end"),
    (r"settling_time", "s", "first time after which Lambda stays below 0.01 (the duration if "
                           "never)"),
    (r"settled", "", "1 if Lambda settled below 0.01, else 0"),
    (r"max_torque", "N m", "largest |torque|"),
    (r"revolutions", "", "turns made: |sum of the spatial rotation increments| / 2 pi"),
    (r"steady_state_attitude_error", "", "mean Lambda over the last 20 % of the run"),
    (r"steady_state_attitude_error_max", "", "largest Lambda over the last 20 % of the run"),
    (r"max_attitude_error_difference", "", "largest |Lambda_exact - Lambda_(6.19)|"),
    # free body
    (r"energy_drift", "", "largest relative change of the kinetic energy"),
    (r"momentum_drift", "", "largest |h - h(0)| / |h(0)| of the spatial angular momentum h"),
    (r"orthogonality_error", "", "largest ||R^T R - I||_F"),
    (r"flips", "", "turns of the middle axis b2 over along the momentum (cosine from "
                    "above 0.5 to below -0.5, or back)"),
    # cascade (chapter 7)
    (r"position_rms_error", "m", "RMS position (or path) error after settle_time"),
    (r"position_max_error", "m", "largest position (or path) error after settle_time"),
    (r"attitude_error_rms", "", "RMS Lambda(R, R_d) after settle_time"),
    (r"max_tilt_command_deg", "deg", "largest commanded tilt after settle_time"),
    (r"thrust_saturation_fraction", "", "fraction of samples with an actuator at a limit "
                                        "(any rotor force, or any of the vehicle's inputs)"),
    (r"altitude_loss", "m", "largest drop below the start height"),
    (r"recovery_time", "s", "from when on Lambda < 0.01 and the position error < 5 cm "
                           "(the duration if never)"),
    (r"recovered", "", "1 if the vehicle recovered before the end, else 0"),
    (r"min_rotor_force", "N", "least rotor force"),
    (r"attitude_error_ratio", "", "path following's attitude-error RMS over tracking's"),
    (r"g_final", "", "|g| = |vee(f)| of the F_R,Omega function at the end"),
    # attitude filters
    (r"estimation_error_rms", "rad", "RMS angle of the filter's estimate from the true "
                                     "attitude of the same IMU sample"),
    (r"measurement_error_rms", "rad", "the same for the raw IMU attitude"),
    # car (chapter 3)
    (r"steady_state_path_error", "m", "largest distance to the path over the last 30 %"),
    (r"(mean|std|max)_steady_state_path_error", "m", "over the six runs of Table 3.2"),
    (r"speed_error_rms", "m/s", "RMS error of the speed along the path (the car: over the "
                                "last 30 %; else after settle_time)"),
    (r"max_steering_deg", "deg", "largest |steering angle|"),
    (r"estimation_error_rms_x[12]", "m", "RMS error of the EKF's estimate of the position "
                                         "x1 or x2"),
    (r"estimation_error_rms_x[34]", "rad", "RMS error of its heading x3 or servo angle x4"),
    (r"estimation_error_rms_linkage", "rad", "RMS error of its estimate of the linkage "
                                             "error (the wheels' angle less the servo's)"),
    (r"estimation_error_rms_x5", "m/s", "RMS error of its speed offset x5 = zeta1"),
    (r"estimation_error_rms_x6", "m/s^2", "RMS error of its x6 = zeta2"),
    # chapters 4-5
    (r"path_error_rms", "m", "RMS distance to the path after settle_time"),
    (r"path_error_max", "m", "largest distance to the path after settle_time"),
    (r"height_offset", "m", "mean z - z_path after settle_time (positive: below the path)"),
    (r"to_cascade", "", "this law's path-error RMS over the cascade's"),
    (r"xi_rms", "", "RMS of the eight transversal states xi (as the law computes them) after "
                    "settle_time"),
    (r"pwm_saturation_fraction", "", "fraction of pwm samples at a limit"),
    (r"pwm_std", "", "standard deviation of the pwm about its 0.1 s moving mean after "
                     "settle_time (mean over the rotors)"),
    (r"zeta2_noise_std", "N/s", "the same for the thrust rate zeta2 the law reads"),
    (r"speed_error_max_\d+", "m/s", "largest |eta12 - speed k| over segment k of the speed "
                                    "profile, from 3 s into it to its end"),
    (r"stop_drift", "m", "largest peak-to-peak range of the arc length eta11 over a "
                         "stopped segment, from 3 s into it"),
    (r"yaw_error_rms", "rad", "RMS yaw error after settle_time"),
    (r"det_D_start", "", "determinant of the decoupling matrix D at the start state"),
    (r"relative_degree_sum", "", "sum of the relative degrees of the virtual outputs"),
    (r"saturation_fraction", "", "fraction of samples with an actuator limit active"),
    (r"input_rank", "", "rank of d(u_t, tau)/du at hover (4: every direction reached)"),
    (r"yaw_rate_max", "rad/s", "largest |yaw rate| over the run"),
    (r"yaw_rate_final", "rad/s", "mean yaw rate over the last second"),
    (r"yaw_rate_predicted", "rad/s", "the steady yaw rate of Lemma 5.6.1"),
    (r"mu2_max", "", "largest |mu2| (internal state, §5.6)"),
    (r"rotor_force_(min|max)", "N", "least / largest force of the two rotors beside the "
                                    "failed one after settle_time"),
    (r"rotor_force_peak", "N", "largest |force| of any rotor over the run"),
    (r"opposite_rotor_force_(min|max)", "N", "least / largest force of the rotor opposite the "
                                             "failed one after settle_time"),
    (r"rotor_saturation_fraction", "", "fraction of rotor samples at a pwm limit"),
    # rotor failure in flight
    (r"detection_delay", "s", "from the failure to the detector's declaration"),
    (r"switch_delay", "s", "from the failure to the switch to the three-rotor law"),
    (r"residual_max_before_failure", "rad/s", "largest motor-speed residual before it"),
    (r"max_deviation_after_failure", "m", "largest distance to the path after it"),
    (r"path_error_rms_before_failure", "m", "RMS distance to the path over the 2 s before "
                                            "the failure"),
    # vehicles and sensors
    (r"hover_position_drift", "m", "largest distance from the start"),
    (r"actuator_saturation_fraction", "", "fraction of samples with an actuator limit active"),
    (r"max_tilt_deg", "deg", "largest tilt"),
    (r"final_body_rate", "rad/s", "|Omega| at the end"),
    (rf"samples_{_CHANNEL}", "", "samples of the channel in the run"),
    (rf"sigma_ratio_{_CHANNEL}", "", "measured over Table 4.1's standard deviation "
                                     "(largest over the components)"),
    (rf"bound_ratio_{_CHANNEL}", "", "largest error over Table 4.1's bound"),
    (r"zeta1_sigma", "N", "standard deviation of the thrust sensor's zeta1"),
    (r"zeta2_sigma", "N/s", "standard deviation of its zeta2"),
]
# metrics a scenario defines its own way (scenario -> entries, looked up first)
SCENARIO_METRICS = {
    "fro-noise": [
        (r"(fro|6\.19)_steady_state_attitude_error_mean", "",
         "the law's mean Lambda over the last 20 % of a run, averaged over the seeds"),
        (r"(fro|6\.19)_steady_state_attitude_error_sd", "",
         "its standard deviation over the seeds"),
        (r"(fro|6\.19)_torque_rms_steady_mean", "N m",
         "RMS |torque| over the last 20 % (the noise passed to the actuators), averaged over "
         "the seeds"),
        (r"(fro|6\.19)_torque_rms_steady_sd", "N m", "its standard deviation over the seeds"),
        (r"(fro|6\.19)_settling_time_mean", "s", "settling time (Lambda below 0.01 for good; "
                                                  "the duration if never), averaged over the "
                                                  "seeds"),
        (r"(fro|6\.19)_max_torque_mean", "N m", "largest |torque|, averaged over the seeds"),
        (r"(fro|6\.19)_settled_fraction", "", "the fraction of the seeds whose run settled"),
        (r"lambda_ratio", "", "the F_R,Omega law's mean steady Lambda over (6.19)'s"),
        (r"torque_ratio", "", "the F_R,Omega law's mean steady torque RMS over (6.19)'s"),
    ],
    "rotor-failure-in-flight": [
        (r"recovery_time", "s", "from the switch until the distance to the path stays within "
                                "recovery_radius (0 if it never left)"),
        (r"altitude_loss", "m", "the most the vehicle sinks below its height at the failure, "
                                "from the failure on"),
        (r"yaw_rate_max", "rad/s", "largest |psi'| of the true state from the failure on"),
        (r"rotor_force_max", "N", "largest rotor force from the failure on"),
        (r"opposite_rotor_force_min", "N", "rotor 4's least force, from 5 s after the switch "
                                           "on"),
        (r"path_error_rms_after_recovery", "m", "RMS distance to the path from 5 s after the "
                                                "switch to the end"),
        (r"speed_error_rms_after_recovery", "m/s", "RMS speed error over the same window"),
    ],
}
_METRICS = [(re.compile(p + "$"), unit, meaning) for p, unit, meaning in METRICS]
_SCENARIO_METRICS = {name: [(re.compile(p + "$"), u, m) for p, u, m in entries]
                     for name, entries in SCENARIO_METRICS.items()}


def key_doc(key: str) -> tuple[str, str]:
    """(unit, meaning) of a dotted config key (a `vehicle_params.*` key falls under
    `vehicle_params`); KeyError if it has none."""
    if key.startswith("vehicle_params."):
        key = "vehicle_params"
    return CONFIG_KEYS[key]


def metric_doc(name: str, scenario: str | None = None) -> tuple[str, str]:
    """(unit, meaning) of a metric, its run prefix removed (as `scenario` defines it where
    that differs); KeyError if it has none."""
    base = run_prefix().sub("", name, count=1)
    for pattern, unit, meaning in _SCENARIO_METRICS.get(scenario, []) + _METRICS:
        if pattern.match(base):
            return unit, meaning
    raise KeyError(name)
