"""Quantities read from logged runs: one home for every metric the scenarios report.

All functions take plain arrays (one row per logged sample) and return arrays or floats:

* `rotations(series, start=0)`: the (N, 3, 3) rotations of a logged series (row-major R);
* `attitude_errors(R, R_d)`: Lambda = ||I - R_d^T R||_F per sample (`cvdrake.so3.distance`);
* `euler_degrees(R)`: z-y-x Euler angles [deg] per sample;
* `tilt_degrees(R)`: angle [deg] of the body axis b3 = R e3 from the vertical e3;
* `yaw_rates(R, Omega)`: the rate [rad/s] of the z-y-x yaw angle psi per sample;
* `position_errors(chi, chi_d)`: chi - chi_d per sample [m];
* `path_distances(chi, path)`: the distance [m] of each position to a path;
* `at_limit(inputs, lower, upper, active=None)` and `saturation_fraction(...)`: which
  samples have an (active) actuator at one of its limits, and their share;
* `Feasibility`, `demand_feasibility(demand, lower, upper, what, unit)` and
  `limit_feasibility(share, what)`: whether a run's actuators can
  do what its law asked (ideal actuators: its peak demand against the vehicle's limits;
  saturating ones: how often they sat at a limit), with the one line saying why;
* `revolutions(R)`: how many turns a sampled attitude has made (float);
* `axis_flips(R, direction, axis)`: how often a body axis turned over relative to a
  direction (the intermediate-axis flips of a free body);
* `settling_time(t, signal, threshold)`: the time after which `signal` stays below
  `threshold` (None if it does not by the last sample);
* `step_metrics(t, y, start, final)`: rise time (10-90 %), overshoot, peak time and 2 %
  settling time of a step response (`StepMetrics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvdrake.so3 import log, rotation_to_euler

__all__ = ["rotations", "attitude_errors", "orthogonality_errors", "euler_degrees",
           "tilt_degrees", "yaw_rates", "position_errors", "path_distances",
           "at_limit", "saturation_fraction", "Feasibility", "demand_feasibility",
           "limit_feasibility", "revolutions", "axis_flips", "settling_time",
           "StepMetrics", "step_metrics",
           "estimation_metrics", "estimate_angles", "SATURATION_TOLERANCE"]

SATURATION_TOLERANCE = 1e-6  # share of an actuator's range that counts as "at the limit"


def _rotation_samples(R, name):
    R = np.asarray(R, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"{name} must be a log of rotations of shape (N, 3, 3), got {R.shape}")
    return R


def rotations(series, start: int = 0) -> np.ndarray:
    """The logged rotations (N, 3, 3) of a series whose columns start..start+9 hold R
    row-major."""
    return np.asarray(series.data[:, start:start + 9], dtype=float).reshape(-1, 3, 3)


def attitude_errors(R, R_d) -> np.ndarray:
    """Lambda = ||I - R_d^T R||_F (the thesis' attitude error, `cvdrake.so3.distance(R_d,
    R)`) per sample of two (N, 3, 3) rotation logs; 0 for equal rotations, 2 sqrt 2 at pi."""
    R, R_d = _rotation_samples(R, "R"), _rotation_samples(R_d, "R_d")
    return np.linalg.norm(np.eye(3) - np.einsum("nji,njk->nik", R_d, R), axis=(1, 2))


def orthogonality_errors(R) -> np.ndarray:
    """||R^T R - I||_F per sample of an (N, 3, 3) rotation log (`cvdrake.so3.
    orthogonality_error` of each); 0 exactly on O(3)."""
    R = _rotation_samples(R, "R")
    return np.linalg.norm(np.einsum("nji,njk->nik", R, R) - np.eye(3), axis=(1, 2))


def euler_degrees(R) -> np.ndarray:
    """z-y-x Euler angles (phi, theta, psi) [deg] per sample of an (N, 3, 3) rotation log."""
    return np.degrees(np.array([rotation_to_euler(r) for r in _rotation_samples(R, "R")]))


def yaw_rates(R, Omega) -> np.ndarray:
    """psi' [rad/s] per sample of an (N, 3, 3) rotation log and its (N, 3) body rates: the
    z-y-x kinematics sec(theta) (q sin(phi) + r cos(phi))."""
    phi, theta, _ = np.radians(euler_degrees(R)).T
    Omega = np.asarray(Omega, dtype=float)
    return (Omega[:, 1] * np.sin(phi) + Omega[:, 2] * np.cos(phi)) / np.cos(theta)


def tilt_degrees(R) -> np.ndarray:
    """Angle [deg] of the body axis b3 = R e3 from the inertial vertical e3, per sample of an
    (N, 3, 3) rotation log: 0 upright (level), 180 upside down."""
    R = _rotation_samples(R, "R")
    return np.degrees(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0)))


def position_errors(chi, chi_d) -> np.ndarray:
    """chi - chi_d [m] per sample of two (N, 3) position logs (norms: `np.linalg.norm(...,
    axis=1)`)."""
    chi, chi_d = np.asarray(chi, dtype=float), np.asarray(chi_d, dtype=float)
    if chi.shape != chi_d.shape or chi.ndim != 2 or chi.shape[1] != 3:
        raise ValueError(f"position logs must both be (N, 3), got {chi.shape} and {chi_d.shape}")
    return chi - chi_d


def path_distances(chi, path) -> np.ndarray:
    """Distance [m] of each position of `chi` (N, 3) to `path` (`cvdrake.paths.Path`)."""
    return np.abs(path.distances(np.asarray(chi, dtype=float)))


def at_limit(inputs, lower, upper, active=None, *, tolerance=SATURATION_TOLERANCE) -> np.ndarray:
    """Per sample of an (N, n) input log: is any active actuator at a limit?

    `lower`, `upper` (n): the limits (infinite ends never count); `active` (n bools, default
    all): which columns count (a failed rotor does not). An input counts as at a limit when
    it is within `tolerance` of the actuator's range (or of max(1, |limit|) for a half-open
    range) from it, or beyond it."""
    u = np.atleast_2d(np.asarray(inputs, dtype=float))
    n = u.shape[1]
    lower = np.broadcast_to(np.asarray(lower, dtype=float), (n,))
    upper = np.broadcast_to(np.asarray(upper, dtype=float), (n,))
    active = np.ones(n, bool) if active is None else np.asarray(active, dtype=bool)
    if active.shape != (n,):
        raise ValueError(f"active must have one entry per input ({n}), got {active.shape}")
    finite = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(finite, upper - lower, 0.0)
    scale = np.where(finite, span, np.maximum(1.0, np.abs(np.where(np.isfinite(lower), lower,
                                                                   np.where(np.isfinite(upper),
                                                                            upper, 1.0)))))
    tol = tolerance * scale
    low = np.isfinite(lower) & (u <= lower + tol)
    high = np.isfinite(upper) & (u >= upper - tol)
    return np.any((low | high)[:, active], axis=1)


def saturation_fraction(inputs, lower, upper, active=None, *,
                        tolerance=SATURATION_TOLERANCE) -> float:
    """Share (0..1) of the samples of an (N, n) input log with an active actuator at a limit
    (see `at_limit`)."""
    mask = at_limit(inputs, lower, upper, active, tolerance=tolerance)
    return float(np.mean(mask)) if mask.size else 0.0


@dataclass(frozen=True)
class Feasibility:
    """Whether a run's actuators can do what its law asked (`feasible`) and the one line
    saying why (`reason`, e.g. "rotor demand 355 N > cap 8.09 N")."""

    feasible: bool
    reason: str


def demand_feasibility(demand, lower, upper, what: str, unit: str) -> Feasibility:
    """Ideal actuators: whether the demand log (N, n) stays within [lower, upper] (per
    entry or one for all), the peak beyond a limit in the reason where not (`what` names
    an entry, e.g. "rotor", `unit` its unit)."""
    u = np.atleast_2d(np.asarray(demand, dtype=float))
    lower = np.broadcast_to(np.asarray(lower, dtype=float), u.shape[1:])
    upper = np.broadcast_to(np.asarray(upper, dtype=float), u.shape[1:])
    if not u.size:
        return Feasibility(True, f"no {what} demand logged")
    above, below = (u - upper).max(), (lower - u).max()
    peak, low = u.max(), u.min()
    if above <= 0.0 and below <= 0.0:
        return Feasibility(True, f"{what} demand {low:.3g} .. {peak:.3g} {unit} within "
                                 f"{lower.min():.3g} .. {upper.max():.3g} {unit}")
    if above >= below:
        cap = upper.ravel()[np.argmax((u - upper).max(axis=0))]
        return Feasibility(False, f"{what} demand {peak:.3g} {unit} > cap {cap:.3g} {unit}")
    floor = lower.ravel()[np.argmax((lower - u).max(axis=0))]
    return Feasibility(False, f"{what} demand {low:.3g} {unit} < floor {floor:.3g} {unit}")


def limit_feasibility(share: float, what: str = "actuators") -> Feasibility:
    """Saturating actuators (they clip what they are sent): feasible, with the `share` of
    samples an active one sat at a limit (`saturation_fraction`) in the reason."""
    if share == 0.0:
        return Feasibility(True, f"{what} never at a limit")
    return Feasibility(True, f"{what} at a limit in {100 * share:.3g} % of samples")


def revolutions(R) -> float:
    """Turns made by a sampled attitude (N, 3, 3): the norm of the summed spatial rotation
    increments `R_k log(R_k^T R_{k+1})` over 2 pi. For rotation about a fixed axis this is
    the angle turned / 2 pi; increments must stay below pi (log at the sampling rate)."""
    R = _rotation_samples(R, "R")
    total = np.zeros(3)
    for a, b in zip(R[:-1], R[1:]):
        total += a @ log(a.T @ b)
    return float(np.linalg.norm(total) / (2 * np.pi))


def axis_flips(R, direction, axis: int = 1) -> int:
    """How often body axis `axis` (0, 1, 2 for b1, b2, b3) of a sampled attitude (N, 3, 3)
    turns over relative to `direction` (3, or (N, 3) per sample, e.g. the angular momentum):
    its cosine with the direction crosses from above +0.5 to below -0.5, or back."""
    R = _rotation_samples(R, "R")
    d = np.broadcast_to(np.asarray(direction, dtype=float), (len(R), 3))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    c = np.einsum("ni,ni->n", R[:, :, axis], d)
    flips, side = 0, np.sign(c[0]) if abs(c[0]) > 0.5 else 0
    for value in c:
        if value > 0.5 and side < 0 or value < -0.5 and side > 0:
            flips += 1
        if abs(value) > 0.5:
            side = np.sign(value)
    return flips


def settling_time(t, signal, threshold: float):
    """The first sample time after which `signal` stays below `threshold` for good: t[0] if
    it never reaches it, None if it is at or above it at the last sample."""
    t, signal = np.asarray(t, dtype=float), np.asarray(signal, dtype=float)
    if t.shape != signal.shape or t.size == 0:
        raise ValueError(f"settling_time needs matching non-empty t and signal, got {t.shape} "
                         f"and {signal.shape}")
    above = np.nonzero(~(signal < threshold))[0]  # NaN counts as above
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


@dataclass(frozen=True)
class StepMetrics:
    """The classical measures of a step response from `start` to `final`: `rise_time` [s]
    (from 10 % to 90 % of the way), `overshoot` (the largest excursion past `final`, as a
    fraction of the step; 0 if none), `peak_time` [s] (of that excursion; None without one)
    and `settling_time` [s] (after which the response stays within `band` of the step of
    `final`). A time is None where the run ends before it."""

    rise_time: float | None
    overshoot: float
    peak_time: float | None
    settling_time: float | None


def step_metrics(t, y, start: float, final: float, *, band: float = 0.02) -> StepMetrics:
    """`StepMetrics` of the sampled response `y` (at times `t` [s], the step at t[0]) going
    from `start` to `final` (either way), times read between samples by linear
    interpolation; ValueError for a zero step or unmatched arrays."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.shape != y.shape or t.size < 2:
        raise ValueError(f"step_metrics needs matching t and y of 2 samples or more, got "
                         f"{t.shape} and {y.shape}")
    step = float(final) - float(start)
    if step == 0.0 or not np.isfinite(step):
        raise ValueError(f"step_metrics needs a finite non-zero step, got {start} -> {final}")
    progress = (y - start) / step  # 0 at the start, 1 at the final value

    def first_crossing(level):
        above = np.nonzero(progress >= level)[0]
        if above.size == 0:
            return None
        k = above[0]
        if k == 0:
            return float(t[0])
        a, b = progress[k - 1], progress[k]
        return float(t[k - 1] + (level - a) / (b - a) * (t[k] - t[k - 1]))

    t10, t90 = first_crossing(0.1), first_crossing(0.9)
    rise = None if t10 is None or t90 is None else t90 - t10
    k_peak = int(np.argmax(progress))
    overshoot = max(0.0, float(progress[k_peak]) - 1.0)
    outside = np.nonzero(~(np.abs(progress - 1.0) <= band))[0]  # NaN counts as outside
    if outside.size == 0:
        settle = float(t[0])
    elif outside[-1] == len(t) - 1:
        settle = None
    else:
        k = outside[-1]  # the last sample outside; the band is entered between k and k + 1
        a, b = abs(progress[k] - 1.0), abs(progress[k + 1] - 1.0)
        settle = float(t[k] + (a - band) / (a - b) * (t[k + 1] - t[k]))
    return StepMetrics(rise, overshoot, float(t[k_peak]) if overshoot > 0.0 else None, settle)


def estimation_metrics(series, late) -> dict:
    """`estimation_error_rms` and `measurement_error_rms` (rad): the RMS angle of the
    attitude filter's estimate (channel ``estimate``, R_hat first) and of the raw IMU
    attitude (channel ``imu_attitude``) from the true attitude of the same IMU sample
    (``imu_truth``), over the samples `late` (a boolean mask); {} without an estimate."""
    if "estimate" not in series:
        return {}
    return {key: float(np.sqrt(np.mean(estimate_angles(series, channel)[late] ** 2)))
            for key, channel in (("estimation_error_rms", "estimate"),
                                 ("measurement_error_rms", "imu_attitude"))}


def estimate_angles(series, channel: str = "estimate") -> np.ndarray:
    """|log(R_true^T R)| [rad] per sample of an attitude channel (the filter's ``estimate``
    or the raw ``imu_attitude``) against ``imu_truth``, the true attitude of the same IMU
    sample."""
    from cvdrake.so3 import log

    truth, other = rotations(series["imu_truth"]), rotations(series[channel])
    return np.array([np.linalg.norm(log(a.T @ b)) for a, b in zip(truth, other)])
