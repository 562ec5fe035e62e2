"""The config grammar and the metrics' meanings: the one home of both.

Every config key of every scenario is declared once here (`Key`: unit, meaning, range,
choices, matrix size); `cvdrake.diagrams.scenario.register` refuses a scenario with a key
that has no declaration and checks each key against it unless the scenario narrows it.
The docs' scenario pages read the declarations, and `tests/test_docs.py` checks that every
metric of the rendered runs has an entry. Keys of the previous release are refused with
their new names (`RENAMED_KEYS`).

`declaration(dotted_key)`, `key_doc(dotted_key)` and `metric_doc(name)` give a
key's `Key`, its (unit, meaning) and a metric's (unit, meaning: one per name); a metric's
name may carry a run prefix (`exact_`, `printed_`, `run<k>_`, `tracking_`, `pathfollow_`, a
vehicle's name, `cascade_`, `cv_`, `cv_augmented_`, `demo_<estimator>_`,
`flips_<estimator>_`: `run_prefix()`) that names which of a scenario's runs it measures.
"""

from __future__ import annotations

import re
import numpy as np

from cvdrake.declarations import Key

__all__ = ["Key", "CONFIG_KEYS", "RENAMED_KEYS", "LAW_TABLES", "declaration", "laws_taking",
           "METRICS", "law_prefix", "run_prefix", "key_doc", "metric_doc"]

_LAMBDA = "Lambda = ||I - R_d^T R||_F"

def _engines():
    from cvdrake.diagrams.fast import ENGINES

    return ENGINES


def _vehicles():
    from cvdrake.vehicles import vehicle_names

    return vehicle_names()


def _laws():
    from cvdrake.controllers import law_names

    return law_names()


def _mixers():
    from cvdrake.diagrams.vehicles import MIXERS

    return MIXERS


INF = float("inf")

CONFIG_KEYS = {
    "duration": Key("s", "simulated time", range=(0.0, INF)),
    "log_period": Key("s", "period of the logged series (and of the replay's frames, at most 60 "
                           "per second)", range=(1e-4, INF)),
    "replay": Key("", "write replay.html with the run's files"),
    "integrator.scheme": Key("", "Drake integrator (runge_kutta3, runge_kutta5, ...)"),
    "integrator.accuracy": Key("", "the integrator's target accuracy (error-controlled schemes)",
                                   range=(1e-14, 0.1)),
    "integrator.max_step": Key("s", "the integrator's largest step", range=(1e-12, 1.0)),
    "engine": Key("", "fast (float-only kernels, one event per sample block) or reference (the "
                      "scalar-generic systems)", choices=_engines),
    "plant": Key("", "compiled (the continuous part as one C++-evaluated system) or python",
                     choices=("compiled", "python")),
    "settle_time": Key("s", "metrics named steady-state or after settling use t >= this",
                            range=(0.0, INF)),
    "noise.profile": Key("", "sensor noise: none, or table-4.1 (every source of Table 4.1 at its "
                             "own rate)", choices=("none", "table-4.1")),
    "noise.scale": Key("", "multiplies every noise standard deviation and bound",
                           range=(0.0, 1e4)),
    "noise.gyro_bias": Key("rad/s", "the gyro's bias at t = 0 per axis (beyond Table 4.1)",
                                    range=(-1.0, 1.0)),
    "noise.gyro_bias_walk": Key("rad/s/sqrt(s)", "density of the gyro bias's random walk",
                                                 range=(0.0, 1.0)),
    "estimator": Key("", "what the law reads. Attitude and cascade scenarios: none (the raw IMU), "
                         "complementary or mekf (an attitude filter on SO(3) with bias "
                         "estimation), truth (the true attitude and rates at the IMU's instants). "
                         "Car scenarios: ekf (the EKF's estimate) or none (the true state)"),
    "seeds": Key("", "noise seeds per law: runs use seed, seed + 1, ...", range=(1, 1000)),
    "case": Key("", "which of compare-controllers' cases to fly: all, circle, fast_circle, "
                    "model_error, upside_down, position_step or attitude_step"),
    "step.position_m": Key("m", "the position step of compare-controllers' position_step "
                                "(a start this far from the hover point in x)",
                           range=(0.01, 5.0)),
    "step.attitude_deg": Key("deg", "the attitude step of compare-controllers' attitude_step "
                                    "(a start turned this far about b1)",
                             range=(1.0, 179.0)),
    "filter.k_P": Key("1/s", "the complementary filter's attitude gain", range=(0.0, 2000.0)),
    "filter.k_I": Key("1/s^2", "the complementary filter's bias gain", range=(0.0, 4e6)),
    "flips_duration": Key("s", "simulated time of the flips runs", range=(1.0, 1e5)),
    "vehicle": Key("", "the vehicle block (`cvdrake.vehicles.vehicle_names()`)",
                       choices=_vehicles),
    "body.m": Key("kg", "mass", range=(1e-6, 1e6)),
    "body.J": Key("kg m^2", "inertia (a number, a diagonal or a 3 x 3 matrix)",
                            range=(1e-9, 1e6), matrix=3),
    "body.g": Key("m/s^2", "gravity (along +z, z down)", range=(0.0, 1000.0)),
    "body.k_t": Key("N s/m", "translational drag (5.2)", range=(0.0, 1e6)),
    "body.k_r": Key("N m s/rad", "rotational drag (5.2)", range=(0.0, 1e6)),
    "vehicle_params": Key("", "the vehicle's own parameters, named as in its parameter class "
                              "(`cvdrake.params`)"),
    "initial.position": Key("m", "start position (x, y, z), z down", range=(-1e6, 1e6)),
    "initial.velocity": Key("m/s", "start velocity", range=(-20.0, 20.0)),
    "initial.rotvec": Key("rad", "start attitude as a rotation vector (for a cascade: turning the "
                                 "heading the outer loop asks for at t = 0)",
                                 range=(-1000.0, 1000.0)),
    "initial.euler_deg": Key("deg", "start attitude as z-y-x Euler angles (phi, theta, psi)",
                                    range=(-80.0, 80.0)),
    "initial.omega": Key("rad/s", "start body rates", range=(-1000.0, 1000.0)),
    "initial.pose": Key("m, m, rad", "the car's start (x1, x2, heading)", range=(-1000.0, 1000.0)),
    "initial.steering_deg": Key("deg", "the car's start steering angle", range=(-27.0, 27.0)),
    "initial.spin": Key("", "rest, or steady: the failed-rotor quadrotor starts at its steady yaw "
                            "rate", choices=("rest", "steady")),
    "attitude.law": Key("", "the attitude law (`cvdrake.controllers.law_names()`: 6.19, 6.23, "
                            "exact, fro, ...); the table's other keys are its parameters "
                            "and follow the law chosen", choices=_laws),
    "baseline.law": Key("", "the law a scenario compares against, its parameters beside it",
                        choices=_laws),
    "attitude.rate_hz": Key("Hz", "rate of the sampled attitude law", range=(1.0, 1e5)),
    "thrust_fraction": Key("", "thrust as a fraction of the weight (attitude-only runs)",
                               range=(0.0, 10.0)),
    "reference.kind": Key("", "attitude reference: constant, sinusoid or flips",
                              choices=("constant", "sinusoid", "flips")),
    "reference.axis": Key("", "axis of the reference's rotation", range=(-1000.0, 1000.0)),
    "reference.amplitude_deg": Key("deg", "amplitude of the sinusoid reference",
                                          range=(0.0, 360.0)),
    "reference.frequency": Key("rad/s", "angular frequency of the sinusoid reference",
                                        range=(0.0, 1000.0)),
    "reference.rate": Key("rad/s", "rate of the flips reference", range=(-1000.0, 1000.0)),
    "mixer": Key("", "priority (attitude first inside the rotor limits) or clip", choices=_mixers),
    "position.type": Key("", "outer loop: tracking (7.5) or pathfollow (§7.2)",
                             choices=("tracking", "pathfollow")),
    "position.k_x": Key("1/s^2", "outer-loop position gain", range=(1e-6, 1e6), matrix=3),
    "position.k_v": Key("1/s", "outer-loop velocity gain", range=(1e-6, 1e6), matrix=3),
    "position.k_i": Key("1/s^3", "outer-loop integral gain (0: no integral action)",
                            range=(0.0, 1e6), matrix=3),
    "position.integral_limit": Key("m/s^2", "bound of the outer loop's integral term per axis "
                                            "(anti-windup)", range=(1e-6, 1e3)),
    "position.omega_terms": Key("", "feed the desired body rates Omega_d (and their derivative) "
                                    "to the inner loop"),
    "position.thrust_projection": Key("", "apply u_t (R_d e3 . R e3), the thrust projected on "
                                          "the body's thrust axis (Lee et al.), instead of u_t"),
    "position.heading_mode": Key("", "heading: fixed, or along the velocity",
                                     choices=("fixed", "velocity")),
    "trajectory.kind": Key("", "the reference: hover, circle, line, figure-eight or sinusoid",
                               choices=("hover", "circle", "line", "figure-eight", "sinusoid")),
    "trajectory.center": Key("m", "its center (x, y, z), z down", range=(-1e4, 1e4)),
    "trajectory.radius": Key("m", "the circle's radius", range=(0.01, 1000.0)),
    "trajectory.size": Key("m", "the figure-eight's size", range=(0.01, 1000.0)),
    "trajectory.direction": Key("", "the line's direction", range=(-1000.0, 1000.0)),
    "trajectory.amplitude": Key("m", "the sinusoid's amplitude", range=(0.0, 100.0)),
    "trajectory.wavenumber": Key("1/m", "the sinusoid's wavenumber", range=(0.0, 100.0)),
    "trajectory.speed": Key("m/s", "speed along the reference", range=(0.0, 20.0)),
    "trajectory.phase": Key("rad", "start angle on the circle or figure-eight",
                                   range=(-1000.0, 1000.0)),
    "trajectory.ramp_time": Key("s", "time to ramp the speed up", range=(0.0, 1e4)),
    "trajectory.hold_time": Key("s", "time held at the start before moving", range=(0.0, 1e4)),
    "path.speed": Key("m/s", "desired speed along the path", range=(-10.0, 10.0)),
    "path.kind": Key("", "the car's path: circle, line or sinusoid",
                         choices=("circle", "line", "sinusoid")),
    "path.radius": Key("m", "the circle's radius", range=(0.1, 1000.0)),
    "path.center": Key("m", "the circle's center (x, y for the car; x, y, z for the level circle)",
                            range=(-1e4, 1e4)),
    "path.direction": Key("", "the line's direction", range=(-1000.0, 1000.0)),
    "path.amplitude": Key("m", "the sinusoid's amplitude", range=(0.0, 100.0)),
    "path.wavenumber": Key("1/m", "the sinusoid's wavenumber", range=(0.0, 100.0)),
    "path.domain": Key("", "the path parameter's interval [lo, hi]", range=(-1e4, 1e4)),
    "path.coefficients": Key("", "the spline's polynomial coefficients (§4.5)",
                                 range=(-1000.0, 1000.0)),
    "path.height": Key("m", "the path's z (z down)", range=(-1e4, 1e4)),
    "tfl.period": Key("s", "period of the sampled law (0: continuous)", range=(0.0, 1.0)),
    "tfl.k_transversal": Key("", "transversal gains (characteristic polynomial, low order first)",
                                 range=(-1e4, 1e8)),
    "tfl.k_tangential": Key("", "tangential gains", range=(-1e4, 1e8)),
    "tfl.k_integral": Key("1/s^5", "integral gain on the transversal outputs (0: none)",
                          range=(0.0, 1e10)),
    "tfl.integral_limit": Key("m/s^4", "bound of the transversal integral terms (anti-windup)",
                              range=(1e-6, 1e8)),
    "tfl.k_yaw": Key("", "yaw gains", range=(0.0, 1e8)),
    "ekf.substeps": Key("", "EKF prediction substeps per IPS sample", range=(1, 64)),
    "linkage_error_deg": Key("deg", "the car's wheels stand this far off the steering command "
                                    "(§3.3.1)", range=(-44.0, 44.0)),
    "ips_marker_offset": Key("m", "offset of the IPS marker from the rear axle",
                                  range=(-1.0, 1.0)),
    "steering_limit": Key("", "saturate the steering at +-27 deg"),
    "speed_profile.times": Key("s", "times of the speed profile's steps", range=(0.0, 1e6)),
    "speed_profile.speeds": Key("m/s", "the speeds from those times on", range=(-20.0, 20.0)),
    "yaw": Key("rad", "the desired yaw (a constant)", range=(-np.pi, np.pi)),
    "yaw.kind": Key("", "the yaw reference: sine or constant", choices=("sine", "constant")),
    "yaw.amplitude": Key("rad", "its amplitude", range=(-np.pi, np.pi)),
    "yaw.frequency": Key("rad/s", "its angular frequency", range=(0.0, 100.0)),
    "model_error.applies_to": Key("", "plant (the flown body is `body` with the factors below, "
                                      "the controllers keep `body`) or controller (the "
                                      "controllers' model is, the flown body keeps `body`)",
                                      choices=("plant", "controller")),
    "model_error.mass_scale": Key("", "factor on the mass of the side `applies_to` names (1: no "
                                      "model error)", range=(0.1, 10.0)),
    "model_error.inertia_scale": Key("", "factors S_i on the inertia's axes of that side (J -> S "
                                         "J S, S = diag(sqrt(S_i)))", range=(0.1, 10.0)),
    "measurement": Key("", "the law's input: sensors (IMU and IPS) or state (the truth)",
                           choices=("state", "sensors")),
    "augmented_noise": Key("", "the thrust states zeta from the noisy thrust sensor instead of "
                               "the law's own integrators"),
    "actuators": Key("", "ideal (thrust and torques as commanded) or rotors (pwm map, motors, "
                         "limits)", choices=("ideal", "rotors")),
    "rotors.reversible": Key("", "rotors that push both ways (pwm in [-cap, cap])"),
    "rotors.motor_time_constant": Key("s", "first-order motor lag", range=(0.0, 1.0)),
    "rotors.l": Key("m", "arm length, rotor to centre (2.8); also the law's input map"),
    "rotors.d": Key("m", "yaw torque per newton of rotor thrust (2.8); also the law's input map"),
    "rotors.pwm_offset_kgf": Key("kgf", "the offset a of the pwm map f = a + b pwm^2 (2.9)"),
    "rotors.pwm_gain_kgf": Key("kgf", "the gain b of the pwm map f = a + b pwm^2 (2.9)"),
    "rotors.pwm_max": Key("", "the largest pwm value of the electronics"),
    "rotors.pwm_cap": Key("", "the pwm limit the motors are held to (at most pwm_max)"),
    "rotors.motor_speed_per_pwm": Key("rad/s", "steady motor speed per pwm unit"),
    "failure.time": Key("s", "when the rotor fails", range=(0.0, 1e6)),
    "detector.threshold": Key("rad/s", "motor-speed residual that counts as a failure",
                                       range=(0.001, 1e4)),
    "detector.persistence": Key("", "consecutive samples over the threshold to declare it",
                                    range=(1, 1000)),
    "detector.latency": Key("s", "extra delay before the switch to the three-rotor law",
                                 range=(0.0, 10.0)),
    "recovery_radius": Key("m", "back within this distance of the path counts as recovered",
                                range=(1e-6, 10.0)),
}

_RUNS = (r"(demo|flips)_(none|complementary|mekf|truth)_", r"exact_", r"printed_", r"run\d+_",
         # compare-controllers: any controller of `cvdrake.diagrams.baselines`, one case
         r"[a-z][a-z0-9_]*?_(circle|fast_circle|model_error|upside_down|position_step"
         r"|attitude_step)_",
         r"tracking_", r"pathfollow_", r"cv_augmented_", r"cascade_", r"cv_")


def law_prefix(law: str) -> str:
    """The metric prefix of a law's run in `compare-attitude-laws`: "law_6_19_" for "6.19"."""
    return "law_" + law.replace(".", "_").replace("-", "_") + "_"


def run_prefix() -> re.Pattern:
    """The prefixes that name one of a scenario's runs, the registered vehicles' names
    (`cv-other-vehicles`) and laws' (`compare-attitude-laws`) among them."""
    from cvdrake.controllers import law_names
    from cvdrake.vehicles import vehicle_names

    vehicles = [re.escape(v) + "_" for v in sorted(vehicle_names(), key=len, reverse=True)]
    laws = [re.escape(law_prefix(law)) for law in sorted(law_names(), key=len, reverse=True)]
    return re.compile("^(" + "|".join(list(_RUNS) + vehicles + laws) + ")")

_CHANNEL = r"(ips_position|ips_velocity|ips_euler|imu_euler|imu_rates)"

METRICS = [
    # attitude (chapter 6)
    (r"initial_attitude_error", "", f"{_LAMBDA} at the start"),
    (r"final_attitude_error", "", f"{_LAMBDA} at the end"),
    (r"settling_time", "s", "first time after which Lambda stays below 0.01 (the duration if "
                           "never)"),
    (r"settled", "", "1 if Lambda settled below 0.01, else 0"),
    (r"laws_unsettled", "", "how many of the compared laws did not settle (stopped, refused "
                            "the start, or still outside Lambda < 0.01 at the end)"),
    (r"rise_time", "s", "time for the rotation angle to fall from 90 % to 10 % of its start "
                        "(the duration if it does not)"),
    (r"overshoot", "", "largest rotation angle past 0, the other way round, as a share of "
                       "the start (0 if none)"),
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
    (r"saturation_fraction", "", "share of samples with an actuator at a limit (a rotor's "
                                 "force or pwm, or any of the vehicle's inputs; a failed "
                                 "rotor is none)"),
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
    # rotor failure in flight
    (r"detection_delay", "s", "from the failure to the detector's declaration"),
    (r"switch_delay", "s", "from the failure to the switch to the three-rotor law"),
    (r"residual_max_before_failure", "rad/s", "largest motor-speed residual before it"),
    (r"max_deviation_after_failure", "m", "largest distance to the path after it"),
    (r"path_error_rms_before_failure", "m", "RMS distance to the path over the 2 s before "
                                            "the failure"),
    # vehicles and sensors
    (r"hover_position_drift", "m", "largest distance from the start"),
    (r"max_tilt_deg", "deg", "largest tilt"),
    (r"max_rotor_force", "N", "largest rotor force"),
    (r"step_rise_time", "s", "time for the step case's error (the distance to the hover point, "
                             "or the angle from R_d) to fall from 90 % to 10 % of its start "
                             "(the duration if never)"),
    (r"step_overshoot", "", "largest excursion of the step case's error past 0, as a share "
                            "of its start"),
    (r"step_settling_time", "s", "time after which the step case's error stays within 2 % "
                                 "of its start (the duration if never)"),
    (r"converged", "", "1 if the run flew its duration within the cascade's limits "
                       "(position error 0.5 m, attitude error rms 0.3 after settle_time), "
                       "else 0"),
    (r"runs_not_converged", "", "how many of the comparison's runs stopped or left the "
                                "cascade's limits"),
    (r"final_body_rate", "rad/s", "|Omega| at the end"),
    (rf"samples_{_CHANNEL}", "", "samples of the channel in the run"),
    (rf"sigma_ratio_{_CHANNEL}", "", "measured over Table 4.1's standard deviation "
                                     "(largest over the components)"),
    (rf"bound_ratio_{_CHANNEL}", "", "largest error over Table 4.1's bound"),
    (r"zeta1_sigma", "N", "standard deviation of the thrust sensor's zeta1"),
    (r"zeta2_sigma", "N/s", "standard deviation of its zeta2"),
    # rotor failure in flight, from the failure on
    (r"recovery_time_after_switch", "s", "from the switch until the distance to the path stays "
                                         "within recovery_radius (0 if it never left)"),
    (r"altitude_loss_after_failure", "m", "the most the vehicle sinks below its height at the "
                                          "failure, from the failure on"),
    (r"yaw_rate_max_after_failure", "rad/s", "largest |psi'| of the true state from the failure "
                                             "on"),
    (r"rotor_force_max_after_failure", "N", "largest rotor force from the failure on"),
    (r"opposite_rotor_force_min_after_recovery", "N", "least force of the rotor opposite the "
                                                      "failed one, from 5 s after the switch on"),
    (r"path_error_rms_after_recovery", "m", "RMS distance to the path from 5 s after the "
                                            "switch to the end"),
    (r"speed_error_rms_after_recovery", "m/s", "RMS speed error over the same window"),
    # fro-noise: per law (fro, 6.19), over the seeds
    (r"(fro|baseline)_steady_state_attitude_error_mean", "",
     "the law's mean Lambda over the last 20 % of a run, averaged over the seeds"),
    (r"(fro|baseline)_steady_state_attitude_error_sd", "",
     "its standard deviation over the seeds"),
    (r"(fro|baseline)_torque_rms_steady_mean", "N m",
     "RMS |torque| over the last 20 % (the noise passed to the actuators), averaged over "
     "the seeds"),
    (r"(fro|baseline)_torque_rms_steady_sd", "N m", "its standard deviation over the seeds"),
    (r"(fro|baseline)_settling_time_mean", "s", "settling time (Lambda below 0.01 for good; "
                                              "the duration if never), averaged over the "
                                              "seeds"),
    (r"(fro|baseline)_max_torque_mean", "N m", "largest |torque|, averaged over the seeds"),
    (r"(fro|baseline)_settled_fraction", "", "the fraction of the seeds whose run settled"),
    (r"lambda_ratio", "", "the F_R,Omega law's mean steady Lambda over the baseline law's"),
    (r"torque_ratio", "", "the F_R,Omega law's mean steady torque RMS over the baseline law's"),
]
_METRICS = [(re.compile(p + "$"), unit, meaning) for p, unit, meaning in METRICS]


RENAMED_KEYS = {
    "fro.function": "attitude.function", "fro.K": "attitude.K", "fro.a": "attitude.a",
    "fro.rate_hz": "attitude.rate_hz",
    "mass": "body.m", "drag.k_t": "body.k_t", "drag.k_r": "body.k_r", "speed": "path.speed",
    "motor_time_constant": "rotors.motor_time_constant",
    "plant_scale.m": "model_error.mass_scale", "plant_scale.J": "model_error.inertia_scale",
    "controller.period": "tfl.period", "controller.k_transversal": "tfl.k_transversal",
    "controller.k_tangential": "tfl.k_tangential", "controller.k_yaw": "tfl.k_yaw",
}
"""Keys of the previous release -> their names now: a config that sets one is refused with
"renamed to" the new name (where the scenario has it)."""


LAW_TABLES = ("attitude", "baseline")
"""The config tables that name an attitude law (`law`) and hold its parameters."""


def laws_taking(name: str) -> tuple:
    """The registered laws that take a parameter `name`."""
    from cvdrake.controllers import law_names, law_spec

    return tuple(law for law in law_names() if name in law_spec(law).parameters)


def _law_parameter(name: str) -> Key:
    """The `Key` the registered laws declare for their parameter `name` (one for all the
    laws that take it: a gain means the same in each); KeyError if none takes it."""
    from cvdrake.controllers import law_spec

    found = {law: law_spec(law).parameters[name] for law in laws_taking(name)}
    if not found:
        raise KeyError(name)
    entries = set(found.values())
    if len(entries) > 1:
        raise ValueError(f"the laws {', '.join(found)} declare their parameter {name!r} "
                         f"differently")
    return entries.pop()


def declaration(key: str) -> Key:
    """The `Key` of a dotted config key (a `vehicle_params.*` key falls under
    `vehicle_params`; a law's parameter in a `LAW_TABLES` table is the law's own
    declaration); KeyError if it has none."""
    if key.startswith("vehicle_params."):
        key = "vehicle_params"
    if key in CONFIG_KEYS:
        return CONFIG_KEYS[key]
    table, _, name = key.partition(".")
    if table in LAW_TABLES and name:
        return _law_parameter(name)
    raise KeyError(key)


def key_doc(key: str) -> tuple[str, str]:
    """(unit, meaning) of a dotted config key (`declaration`); KeyError if it has none."""
    entry = declaration(key)
    return entry.unit, entry.meaning


def metric_doc(name: str) -> tuple[str, str]:
    """(unit, meaning) of a metric, its run prefix removed (one meaning per name); KeyError
    if it has none."""
    base = run_prefix().sub("", name, count=1)
    for pattern, unit, meaning in _METRICS:
        if pattern.match(base):
            return unit, meaning
    raise KeyError(name)
