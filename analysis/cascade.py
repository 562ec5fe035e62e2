"""The quadrotor cascade at hover (chapter 7, §8.2.2): stability of the sampled loop, its
time scales, and the outer-loop bandwidth at which the cascade is lost.

The loop is the `cascade-upside-down` one without noise, started at its hover point: the
quadrotor with motors and the pwm map, the inner (6.19) loop at 1 kHz, the tracking outer
loop at 100 Hz. It is linearised as its map over one outer period (`period_map`, 10 ms,
AutoDiffXd through every block, R reduced to SO(3)); states that only count time (a
clock: x+ = x + const, read by nothing) are left out. Stable means a spectral radius
below 1; continuous-time equivalents are log(mu) / T.

Gains: inner `k1 = w_i^2`, `k2 = 2 w_i` (critically damped, w_i = 10 rad/s by default);
outer `k_x = w_o^2`, `k_v = 2 w_o`. The sweep lowers the time-scale ratio w_i / w_o and
checks each point twice: the spectral radius of the period map, and a 12 s simulation
from 0.2 m off the hover point (diverged, or the final error).
"""

from __future__ import annotations

import numpy as np

from cvdrake.analysis.linearize import period_map
from cvdrake.controllers.position import OUTER_PERIOD

__all__ = ["hover_cascade", "cascade_spectrum", "simulate_offset", "bandwidth_sweep"]



def hover_cascade(w_o, w_i=10.0, offset=(0.0, 0.0, 0.0), omega_terms=True):
    """(diagram, cascade, initialize) of the noise-free hover cascade with the gains of the
    module doc, started `offset` [m] from its hover point; `omega_terms`: the outer loop
    passes Omega_d, Omega_d' to the inner loop."""
    from cvdrake.diagrams.cascade import build_cascade, cascade_defaults, trajectory_table

    target = np.array([0.0, 0.0, -1.0])
    cfg = cascade_defaults(
        1.0, trajectory=trajectory_table("hover", center=target.tolist()),
        initial={"position": (target + np.asarray(offset, float)).tolist(),
                 "rotvec": [0.0, 0.0, 0.0]})
    cfg["noise"]["profile"] = "none"
    cfg["engine"] = "reference"  # the period map is taken on the scalar-generic diagram
    cfg["attitude"].update(K1=w_i ** 2, K2=2.0 * w_i)
    cfg["position"].update(k_x=w_o ** 2, k_v=2.0 * w_o, omega_terms=bool(omega_terms))
    build = build_cascade(cfg, label="hover cascade")
    return build.diagram, build.cascade, build.initialize


def _clocks(Phi):
    n = len(Phi)
    out = []
    for i in range(n):
        row = np.delete(Phi[i], i)
        col = np.delete(Phi[:, i], i)
        if abs(Phi[i, i] - 1.0) < 1e-12 and not row.any() and not col.any():
            out.append(i)
    return out


def cascade_spectrum(w_o, w_i=10.0, omega_terms=True):
    """Eigenvalues of the hover cascade's period map (module doc): a dict with the
    spectral radius, the continuous-time equivalents of the non-zero ones, and the drift
    of the state over the period (0 at an exact equilibrium, clocks aside)."""
    from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, make_simulator, prime_sample_holds

    diagram, cascade, init = hover_cascade(w_o, w_i, omega_terms=omega_terms)
    sim = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
    ctx = sim.get_mutable_context()
    init(ctx)
    prime_sample_holds(diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.5)  # motors and holds at their hover values, on a period boundary
    xc = ctx.get_continuous_state_vector().CopyToVector()
    R_at = _rotation_offset(xc)
    lin = period_map(diagram, ctx, OUTER_PERIOD, so3_offsets=(R_at,))
    keep = [i for i in range(len(lin.A)) if i not in _clocks(lin.A)]
    A = lin.A[np.ix_(keep, keep)]
    mu = np.linalg.eigvals(A)
    live = mu[np.abs(mu) > 1e-9]
    s = np.log(live.astype(complex)) / OUTER_PERIOD
    s = s[np.lexsort((s.imag, -s.real))]
    return {"w_o": float(w_o), "w_i": float(w_i), "ratio": float(w_i / w_o),
            "spectral_radius": float(np.max(np.abs(mu))), "stable": bool(np.max(np.abs(mu)) < 1),
            "states": len(keep), "deadbeat_modes": int(len(mu) - len(live)),
            "slowest": s[:6], "continuous_equivalents": s}


def _rotation_offset(x):
    """Where the body's R (identity at hover, yaw aside) sits in a continuous state."""
    for k in range(len(x) - 8):
        R = x[k:k + 9].reshape(3, 3)
        if np.allclose(R.T @ R, np.eye(3), atol=1e-9) and abs(R[2, 2] - 1.0) < 1e-6:
            return k
    raise ValueError("no rotation matrix found in the cascade's continuous state")


def simulate_offset(w_o, w_i=10.0, offset=(0.2, 0.0, 0.0), duration=12.0, omega_terms=True):
    """Final position error [m] after `duration` s from `offset`, inf if the run diverges
    or a system stops it."""
    from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, make_simulator, prime_sample_holds

    diagram, cascade, init = hover_cascade(w_o, w_i, offset, omega_terms)
    sim = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
    ctx = sim.get_mutable_context()
    init(ctx)
    prime_sample_holds(diagram, ctx)
    try:
        sim.Initialize()
        sim.AdvanceTo(duration)
    except (RuntimeError, ValueError):
        return float("inf")
    port = cascade.state_port
    chi = np.asarray(port.Eval(port.get_system().GetMyContextFromRoot(ctx)))[12:15]
    err = float(np.linalg.norm(chi - np.array([0.0, 0.0, -1.0])))
    return err if np.isfinite(err) and err < 1e3 else float("inf")


def bandwidth_sweep(ratios=(10, 7, 5, 4, 3.5, 3.2, 3, 2.8, 2.5, 2, 1.5, 1.0), w_i=10.0,
                    simulate=True, omega_terms=True):
    """Per ratio w_i / w_o: the spectral radius and (with `simulate`) the final error of
    the offset run. Returns the list of points and the largest ratio found unstable."""
    points = []
    for ratio in ratios:
        point = cascade_spectrum(w_i / ratio, w_i, omega_terms)
        if simulate:
            point["final_error_m"] = simulate_offset(w_i / ratio, w_i,
                                                     omega_terms=omega_terms)
        points.append(point)
    lost = [p["ratio"] for p in points if not p["stable"]]
    return points, (max(lost) if lost else None)
