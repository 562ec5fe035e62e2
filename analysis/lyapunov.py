"""Sampled Lyapunov checks: dV/dt along the closed loop, exactly, on >= 10^4 states.

States are drawn uniformly on SO(3) (Haar measure) up to a distance bound from R_d, body
rates uniformly in a ball, and reference rates and accelerations in balls (tracking). Along
the closed loop `R' = R hat(Omega)`, `Omega' = u(R, Omega, R_d, Omega_d, u_d)` (the law's
angular acceleration), `R_d' = R_d hat(Omega_d)`, `Omega_d' = u_d`, every quantity is
carried as a second-order Taylor `Jet` in time, so dV/dt (and f'' where V contains f')
are exact to rounding, with no finite differences. A violation is a sample with
dV/dt > tol * (1 + |V|).

Candidates (`candidates()`): every registered attitude law (`cvdrake.controllers.law_names()`)
with its own V (the controller's `lyapunov_rate`), and the printed one:
* `exact`: the class-C_R law with exact derivatives, V = 1/2 |f'|^2 + 1/2 f^T K1 f
  (ERRATA 15; f'' + K2 f' + K1 f = 0 gives dV/dt = -f'^T K2 f').
* `6.19`: (6.19) with V = 1/2 f^T K1 f + 1/2 |e_Omega|^2, f = log(R_d^T R),
  e_Omega = Omega - E^T Omega_d (ERRATA 14; dV/dt = -e^T K2 e for scalar K1 only).
* `6.23`: (6.23) with V as for the exact law, f = R_d^T R - R^T R_d (local: Lambda < 2).
* `fro`: the F_{R,Omega} law g' = -K g with V = |g|^2 / 2 (dV/dt = -g^T K g; its own V,
  `check_fro` below for one on the attitude too).
* `6.19-printed`: (6.19) with the printed V (6.14) = 1/2 |g|^2 + 1/2 |K1 f|^2, g the
  printed (6.13) (= e_Omega, by the false Proposition 6.3.8).
* `lemma-5.6.1`: the body rates with rotor drag (5.14), V = sum J_i x_i^2 (5.16).

Beyond the thesis, `check_fro(name)` for the F_{R,Omega} controller g' = -K g
(`cvdrake.controllers.velocity_errors`), V = alpha |g|^2 / 2 + |log E|^2 / 2: along the loop
dV/dt = -alpha g^T K g + phi . (Omega - E^T Omega_d) with phi = log E, and on g = 0 the
second term is the reduced dynamics' dV_r/dt for any reference (`REDUCED_RATE`):
-|phi|^2 for examples 1, 2, 5 and -2 theta sin(theta) (theta = |phi|) for 3, 4 (whose
reduced flow stops at theta = pi). Off g = 0 the cross term phi . g is dominated where
4 alpha k w(theta) > theta^2 (w the reduced rate's magnitude): everywhere for 1 and 2 with
alpha k = 1, up to 159.6 deg (8 sin theta > theta) for 3 and 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvdrake.controllers import attitude_law, closed_loop_jets, law_names
from cvdrake.controllers.attitude import LocalController
from cvdrake.params import RigidBodyParams
from cvdrake.plants import RIGID_BODY_STATE
from cvdrake.scalar import checked_number
from cvdrake.so3 import distance, exp, log

__all__ = ["LyapunovReport", "sample_attitude_states", "check_attitude_candidate",
           "check_body_rate_drag", "region_of_attraction", "candidates", "check_fro",
           "REDUCED_RATE"]

_PRINTED = "6.19-printed"  # (6.19) with the printed V (6.14)


def candidates() -> tuple:
    """The candidates of the module doc: the registered laws and the printed (6.19)."""
    return law_names() + (_PRINTED,)


@dataclass
class LyapunovReport:
    """`v_dot` per sample, its maximum, the violating samples and where they are (Lambda
    of each violation)."""

    name: str
    samples: int
    v_dot: np.ndarray
    V: np.ndarray
    lam: np.ndarray
    tolerance: float

    @property
    def violations(self):
        """Indices of the samples where dV/dt exceeds the tolerance (relative to 1 + |V|)."""
        return np.nonzero(self.v_dot > self.tolerance * (1.0 + np.abs(self.V)))[0]

    @property
    def max_v_dot(self):
        """The largest dV/dt over the samples."""
        return float(np.max(self.v_dot))

    def summary(self):
        """{samples, max_v_dot, violations, violation_fraction, min_lambda_of_violation}
        (the last None without a violation)."""
        bad = self.violations
        return {"samples": self.samples, "max_v_dot": self.max_v_dot,
                "violations": int(bad.size),
                "violation_fraction": float(bad.size / self.samples),
                "min_lambda_of_violation": float(self.lam[bad].min()) if bad.size else None}


def _haar_angles(rng, n, max_angle):
    """Rotation angles of Haar-uniform rotations, conditioned on angle <= max_angle
    (density proportional to 1 - cos(theta))."""
    grid = np.linspace(0.0, max_angle, 4001)
    cdf = grid - np.sin(grid)
    return np.interp(rng.uniform(0, cdf[-1], n), cdf, grid)


def _ball(rng, n, radius):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * (radius * rng.uniform(0, 1, (n, 1)) ** (1 / 3))


def sample_attitude_states(n, *, max_lambda=2 * np.sqrt(2) * 0.999, max_rate=2.0,
                           tracking=True, reference_rate=1.0, reference_accel=1.0, seed=0):
    """n samples (R, Omega, R_d, Omega_d, u_d): R_d uniform on SO(3), R uniform among the
    rotations within Lambda(R, R_d) <= max_lambda, rates in balls [rad/s, rad/s^2]."""
    rng = np.random.default_rng(seed)
    max_angle = float(np.arccos(np.clip(1.0 - max_lambda ** 2 / 4.0, -1.0, 1.0)))
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = _haar_angles(rng, n, max_angle)
    out = []
    rd_axes = rng.normal(size=(n, 3))
    rd_angles = _haar_angles(rng, n, np.pi)
    W = _ball(rng, n, max_rate)
    Wd = _ball(rng, n, reference_rate) if tracking else np.zeros((n, 3))
    Ud = _ball(rng, n, reference_accel) if tracking else np.zeros((n, 3))
    for k in range(n):
        R_d = exp(rd_angles[k] * rd_axes[k] / np.linalg.norm(rd_axes[k]))
        R = R_d @ exp(angles[k] * axes[k])
        out.append((R, W[k], R_d, Wd[k], Ud[k]))
    return out


# implements: (6.14) (6.15) -- printed V, its exact dV/dt, ERRATA 15
def _printed_v_and_rate(ctrl, R, W, R_d, W_d, u_d):
    """(V, dV/dt) of the printed V (6.14) = 1/2 |e_Omega|^2 + 1/2 |K1 log E|^2 along (6.19)."""
    u = ctrl.law(R, W, R_d, W_d, u_d)[0]  # the closed loop's Omega'
    Rj, Rdj, Wj, Wdj = closed_loop_jets(R, W, R_d, W_d, u_d, u)
    E = Rdj.T @ Rj
    e = Wj - E.T @ Wdj
    K1f = ctrl.K1 @ log(E)
    V = 0.5 * (e @ e) + 0.5 * (K1f @ K1f)
    return V.v, V.d1


def check_attitude_candidate(name, *, samples=10000, tolerance=1e-9, body=None,
                             sampling=None, **parameters):
    """dV/dt of candidate `name` (module doc) on `samples` states (`sample_attitude_states`
    with the keywords `sampling`), the law with its `parameters` (e.g. K1, K2; the law's
    defaults otherwise); a LyapunovReport."""
    if name not in candidates():
        raise ValueError(f"unknown candidate {name!r}; available: {', '.join(candidates())}")
    body = RigidBodyParams() if body is None else body
    ctrl = attitude_law("6.19" if name == _PRINTED else name, J=body.J, **parameters)
    rate = ((lambda *x: _printed_v_and_rate(ctrl, *x)) if name == _PRINTED
            else ctrl.lyapunov_rate)
    states = sample_attitude_states(samples, **(sampling or {}))
    V, Vd, lam = np.empty(samples), np.empty(samples), np.empty(samples)
    for k, (R, W, R_d, W_d, u_d) in enumerate(states):
        V[k], Vd[k] = rate(R, W, R_d, W_d, u_d)
        lam[k] = distance(R_d, R)
    return LyapunovReport(name, samples, Vd, V, lam, tolerance)


# implements: (5.14) (5.16) -- Lemma 5.6.1
def check_body_rate_drag(*, J=None, k_r=0.05, samples=10000, max_rate=20.0, seed=0,
                         tolerance=1e-12):
    """Lemma 5.6.1: dV/dt of V = sum J_i x_i^2 along (5.14) (rotor drag k_r [N m s])."""
    J = np.diag(RigidBodyParams().J) if J is None else np.asarray(J, float)
    Jx, Jy, Jz = J
    x = _ball(np.random.default_rng(seed), samples, max_rate)
    x4, x5, x6 = x.T
    dx = np.column_stack([-((Jz - Jy) / Jx) * x5 * x6 - k_r * x4 / Jx,
                          -((Jx - Jz) / Jy) * x4 * x6 - k_r * x5 / Jy,
                          -((Jy - Jx) / Jz) * x4 * x5 - k_r * x6 / Jz])
    V = x ** 2 @ J
    v_dot = 2.0 * np.sum(J * x * dx, axis=1)
    # the proof's bound: dV/dt = -2 k_r |x|^2
    report = LyapunovReport("lemma-5.6.1", samples, v_dot, V, np.zeros(samples), tolerance)
    report.bound_error = float(np.max(np.abs(v_dot + 2.0 * k_r * np.sum(x ** 2, axis=1))))
    return report


def region_of_attraction(*, K1=9.0, K2=6.0, samples=200, duration=8.0, seed=0, body=None,
                         workers=None, scheduler=None, batch=10):
    """(6.23) regulated to R_d = I from rest at sampled attitudes over 0 < Lambda < 2 sqrt 2
    (without the band |Lambda - 2| < 0.01 around the law's singular set, where the torque
    is unbounded and a run is only stiffness): per sample (Lambda(0), converged), by
    simulating the continuous loop in 0.5 s chunks, `batch` samples per task on dask
    (`cvdrake.analysis.campaign.map_tasks`: `workers` local processes or a `scheduler`).
    Converged: Lambda < 1e-4 by `duration`; not converged: otherwise, including runs that
    reach the law's singular set (|Lambda - 2| < 1e-3, where its torque is unbounded) or
    blow up (|Omega| > 100 rad/s), or turn stiff near the singular set (more than 50000
    steps, or a step below 1e-7 s); a monitor and the integrator end those runs at once."""
    from cvdrake.analysis.campaign import map_tasks

    body = RigidBodyParams() if body is None else body
    rng = np.random.default_rng(seed)
    lam0 = rng.uniform(0.05, 2 * np.sqrt(2) * 0.995 - 0.02, samples)
    lam0 = np.where(lam0 > 1.99, lam0 + 0.02, lam0)  # skip [1.99, 2.01]
    starts = []
    for lam in lam0:
        axis = rng.normal(size=3)
        starts.append((float(lam), axis / np.linalg.norm(axis)))
    tasks = [(K1, K2, duration, body, starts[i:i + batch]) for i in range(0, samples, batch)]
    return [r for chunk in map_tasks(_roa_batch, tasks, workers=workers, scheduler=scheduler)
            for r in chunk]


def _roa_batch(task):
    """Worker task of `region_of_attraction`: (Lambda(0), converged) per start."""
    from pydrake.systems.framework import EventStatus

    from cvdrake.diagrams.attitude import build_attitude_loop
    from cvdrake.diagrams.simulation import IntegratorSettings, make_simulator
    from cvdrake.plants import rigid_body_state
    from cvdrake.references import constant

    K1, K2, duration, body, starts = task
    result = []
    for lam, axis in starts:
        angle = float(np.arccos(1.0 - lam ** 2 / 4.0))
        loop = build_attitude_loop(LocalController(J=body.J, K1=K1, K2=K2), constant(),
                                   vehicle=None, body=body)
        sim = make_simulator(loop.diagram, IntegratorSettings(accuracy=1e-8))
        integrator = sim.get_mutable_integrator()
        integrator.set_requested_minimum_step_size(1e-7)  # stiff near the singular set:
        integrator.set_throw_on_minimum_step_size_violation(True)  # a failed run, not a hang
        ctx = sim.get_mutable_context()
        loop.set_state(ctx, rigid_body_state(R=exp(angle * axis)))
        plant = loop.plant_or_vehicle
        plant_ctx = plant.GetMyContextFromRoot(ctx)

        steps = [0]

        def monitor(_root, plant=plant, plant_ctx=plant_ctx, steps=steps):
            steps[0] += 1
            x = plant_ctx.get_continuous_state_vector().CopyToVector()
            lam_now = distance(np.eye(3), x[RIGID_BODY_STATE["R"]].reshape(3, 3))
            if (not np.all(np.isfinite(x)) or np.linalg.norm(x[RIGID_BODY_STATE["Omega"]]) > 100.0
                    or abs(lam_now - 2.0) < 1e-3 or steps[0] > 50000):
                return EventStatus.ReachedTermination(plant, "left the region")
            return EventStatus.Succeeded()

        sim.set_monitor(monitor)
        converged = False
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                for k in range(1, int(np.ceil(duration / 0.5)) + 1):
                    status = sim.AdvanceTo(min(0.5 * k, duration))
                    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
                        break
                    x = np.asarray(plant.get_output_port().Eval(plant_ctx))
                    if distance(np.eye(3), x[RIGID_BODY_STATE["R"]].reshape(3, 3)) < 1e-4:
                        converged = True
                        break
            except (RuntimeError, ValueError):
                converged = False
        result.append((float(lam), converged))
    return result


REDUCED_RATE = {"1": lambda th: -th ** 2, "2": lambda th: -th ** 2,
                "3": lambda th: -2.0 * th * np.sin(th), "4": lambda th: -2.0 * th * np.sin(th),
                "5": lambda th: -th ** 2}
"""dV_r/dt of V_r = |log E|^2 / 2 on g = 0, per F_{R,Omega} example, as a function of the
angle theta of E (module doc)."""


def check_fro(name, *, K=5.0, alpha=None, samples=2000, tolerance=1e-9, body=None,
              **sampling):
    """The sampled Lyapunov check of the F_{R,Omega} controller of example `name` (module
    doc) on `samples` states of `sample_attitude_states` (tracking references by default),
    with V = alpha |g|^2 / 2 + |log E|^2 / 2 (alpha = 1 / K by default). Every quantity
    is a time `Jet` along R' = R hat(Omega), Omega' the controller's (its torque through the
    body: `law`'s first value). `K` [1/s] and `alpha` are positive numbers. Returns a dict: the
    LyapunovReport summary of dV/dt, the largest |g' + K g| relative to 1 + |g| (g' from
    the jets, a differentiation independent of the controller's AutoDiffXd), the largest
    error of dV_r/dt on g = 0 (Omega solved from g = 0) against `REDUCED_RATE`, the
    smallest angle [deg] of a violation, and the samples where A2 fails (skipped)."""
    from cvdrake.controllers.velocity_errors import (
        FROmegaController,
        flow_derivatives,
        fro_function,
    )

    g_of = fro_function(name)
    name = str(name)
    for label, value in (("K", K), ("alpha", 1.0 if alpha is None else alpha)):
        checked_number(value, label, "check_fro", positive=True, why="V needs a decaying g")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"check_fro: samples must be a positive integer, got {samples!r}")
    checked_number(tolerance, "tolerance", "check_fro")
    body = RigidBodyParams() if body is None else body
    if not isinstance(body, RigidBodyParams):
        raise ValueError(f"check_fro: body must be a RigidBodyParams, got "
                         f"{type(body).__name__}")
    law = FROmegaController(name, J=body.J, K=K)
    alpha = 1.0 / K if alpha is None else float(alpha)
    states = sample_attitude_states(samples, **(sampling or {}))
    V, Vd, lam, angles = [], [], [], []
    exact, reduced, singular = 0.0, 0.0, 0
    for R, W, R_d, W_d, u_d in states:
        try:
            accel, _, g, _, _ = law.law(R, W, R_d, W_d, u_d)
        except ValueError:  # A2 fails at this state
            singular += 1
            continue
        Rj, Rdj, Wj, Wdj = closed_loop_jets(R, W, R_d, W_d, u_d, accel)
        gj = g_of(Rj, Rdj, Wj, Wdj, 1.0)
        phi = log(Rdj.T @ Rj)
        Vj = 0.5 * alpha * (gj @ gj) + 0.5 * (phi @ phi)
        g_dot = np.array([e.d1 for e in gj], float)
        exact = max(exact, float(np.abs(g_dot + law.K @ g).max() / (1.0 + np.abs(g).max())))
        V.append(float(Vj.v))
        Vd.append(float(Vj.d1))
        lam.append(float(distance(R_d, R)))
        # on g = 0: g is affine in Omega for every example, so one Newton step solves it
        g0, _, B = flow_derivatives(g_of, R, R_d, np.zeros(3), W_d, u_d)
        W_star = np.linalg.solve(B, -g0)
        Rj, Rdj, Wj, Wdj = closed_loop_jets(R, W_star, R_d, W_d, u_d, np.zeros(3))
        phi = log(Rdj.T @ Rj)
        Vr = 0.5 * (phi @ phi)
        theta = float(np.linalg.norm(log(R_d.T @ R)))
        angles.append(theta)
        reduced = max(reduced, abs(float(Vr.d1) - float(REDUCED_RATE[name](theta))))
    if not V:
        raise ValueError(f"check_fro: A2 fails at every one of the {samples} sampled states "
                         f"of example {name}")
    report = LyapunovReport(f"fro-{name}", len(V), np.array(Vd), np.array(V),
                            np.array(lam), tolerance)
    bad = report.violations
    return {**report.summary(), "function": name, "alpha": alpha, "K": float(K),
            "angle_deg": np.degrees(angles).tolist(), "V": report.V.tolist(),
            "v_dot": report.v_dot.tolist(),
            "exactness_error": exact, "reduced_rate_error": reduced,
            "min_angle_of_violation_deg":
                float(np.degrees(np.array(angles)[bad].min())) if bad.size else None,
            "a2_fails": singular}
