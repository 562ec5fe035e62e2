"""The quadrotor cascade at hover (chapter 7, §8.2.2): stability of the sampled loop, its
time scales, and the outer-loop bandwidth at which the cascade is lost.

The loop is the `cascade-upside-down` one without noise, started at its hover point: the
quadrotor with motors and the pwm map, the inner (6.19) loop at 1 kHz, the tracking outer
loop at 100 Hz. It is linearised as its map over one outer period (`period_map`, 10 ms,
AutoDiffXd through every block, R reduced to SO(3)); states that nothing drives (x+ = x +
const: a clock, or the outer loop's integral term at zero integral gain) are left out.
Stable means a spectral radius below 1; continuous-time equivalents are log(mu) / T.

Gains: inner `k1 = w_i^2`, `k2 = 2 w_i` (critically damped, w_i = 10 rad/s by default);
outer `k_x = w_o^2`, `k_v = 2 w_o`. The sweep lowers the time-scale ratio w_i / w_o and
checks each point twice: the spectral radius of the period map, and a 12 s simulation
from 0.2 m off the hover point (diverged, or the final error).

With an attitude filter between the IMU and the inner loop (`estimator`: "complementary" or
"mekf", tuned for Table 4.1's sensors and the gyro-bias walk of `filter-vs-raw`, 1e-4
rad/s/sqrt(s); the run itself noise-free): `filter_spectra` compares the period maps with
and without a filter, and `filter_gain_sweep` raises the complementary filter's gains to
where the cascade loses stability. The filter's error does not depend on the vehicle's
motion (`cvdrake.attitude_filters`), so the map is triangular: its eigenvalues are the
filter-free cascade's plus the filter's own, per period `error_modes ** 10`.
"""

from __future__ import annotations

import numpy as np

from cvdrake.analysis.linearize import full_state, period_map
from cvdrake.controllers.position import OUTER_PERIOD
from cvdrake.plants import RIGID_BODY_STATE
from cvdrake.scalar import checked_number

__all__ = ["hover_cascade", "cascade_spectrum", "hover_mass_sensitivity", "simulate_offset",
           "bandwidth_sweep", "HoverEquilibrium", "cascade_lyapunov", "hover_filter",
           "filter_spectra", "filter_gain_sweep", "rotation_blocks", "FILTER_WALK",
           "SWEEP_POINTS", "SWEEP_BIAS_ERROR"]

def _positive(where, **values):
    """Each value as a float if it is a positive finite number (`checked_number`)."""
    return [checked_number(value, name, where, positive=True)
            for name, value in values.items()]


FILTER_WALK = 1e-4
"""The gyro-bias walk [rad/s/sqrt(s)] the analysed filters are tuned for (`filter-vs-raw`'s)."""


def _complementary_gains(k_P, k_I):
    """(k_P, k_I), each defaulting to the scenarios' `filter` table."""
    from cvdrake.diagrams.attitude import FILTER_TABLE

    return (FILTER_TABLE["k_P"] if k_P is None else k_P,
            FILTER_TABLE["k_I"] if k_I is None else k_I)


def _mekf_tuning():
    """The analysed MEKF's (gyro_sigma [rad/s], attitude_sigma [rad], bias_walk
    [rad/s/sqrt(s)]): Table 4.1's sensors and FILTER_WALK."""
    from cvdrake.diagrams.attitude import noise_table
    from cvdrake.sensors import NoiseProfile

    noise = NoiseProfile.from_table(noise_table())
    return noise.noise("imu_rates").sigma, noise.noise("imu_euler").sigma, FILTER_WALK


def hover_filter(kind, k_P=None, k_I=None, b0=None):
    """The attitude filter `kind` ("none": None; "complementary" with gains `k_P`, `k_I`,
    default the scenarios', unstable ones allowed; "mekf", started at its steady
    covariance so that its gain is the stationary one) tuned as in the module doc, with
    the initial bias estimate `b0` [rad/s] (default 0, the true bias of these runs)."""
    from cvdrake.attitude_filters import ComplementaryFilter
    from cvdrake.sensors import IMU_PERIOD

    if kind in ("none", "mekf") and (k_P is not None or k_I is not None):
        raise ValueError(f"hover_filter: k_P and k_I are the complementary filter's gains, "
                         f"not the {kind!r} estimator's")
    if kind == "none":
        return None
    if kind == "complementary":
        k_P, k_I = _complementary_gains(k_P, k_I)
        return ComplementaryFilter(k_P=k_P, k_I=k_I, period=IMU_PERIOD, allow_unstable=True,
                                   b0=b0)
    from cvdrake.attitude_filters import MultiplicativeEKF, steady_covariance

    if kind != "mekf":
        raise ValueError(f"unknown attitude filter {kind!r}; known: none, complementary, mekf")
    sigmas = _mekf_tuning()
    return MultiplicativeEKF(gyro_sigma=sigmas[0], attitude_sigma=sigmas[1],
                             bias_walk=sigmas[2], period=IMU_PERIOD,
                             initial_covariance=steady_covariance(*sigmas, IMU_PERIOD)[0],
                             b0=b0)



def hover_cascade(w_o, w_i=10.0, offset=(0.0, 0.0, 0.0), omega_terms=True, estimator=None,
                  plant="compiled"):
    """(diagram, cascade, initialize) of the noise-free hover cascade with the gains of the
    module doc, started `offset` [m] from its hover point; `omega_terms`: the outer loop
    passes Omega_d, Omega_d' to the inner loop; `estimator`: an attitude filter system
    (`hover_filter`) or None; `plant`: "compiled" (the vehicle's continuous part in C++,
    its numbers frozen) or "python" (the body a numeric parameter of its Context, for
    derivatives with respect to it, `hover_mass_sensitivity`)."""
    from cvdrake.diagrams.cascade import build_cascade, cascade_defaults, trajectory_table

    target = np.array([0.0, 0.0, -1.0])
    cfg = cascade_defaults(
        1.0, trajectory=trajectory_table("hover", center=target.tolist()),
        initial={"position": (target + np.asarray(offset, float)).tolist(),
                 "rotvec": [0.0, 0.0, 0.0]})
    cfg["noise"]["profile"] = "none"
    cfg["engine"] = "reference"  # the period map is taken on the scalar-generic diagram
    cfg["plant"] = plant
    cfg["attitude"].update(K1=w_i ** 2, K2=2.0 * w_i)
    cfg["position"].update(k_x=w_o ** 2, k_v=2.0 * w_o, omega_terms=bool(omega_terms))
    build = build_cascade(cfg, label="hover cascade", estimator=estimator)
    return build.diagram, build.cascade, build.initialize


def _undriven(lin):
    """The states of the period map `lin` (a Linearization) that nothing drives (x+ = x +
    const) and that are read by nothing (a clock), or, outside a rotation's coordinates, by
    some blocks (a held constant: the outer loop's integral term without integral gain).
    The map is block-triangular in them, so the other states' eigenvalues are the loop's
    and each left out only adds an eigenvalue 1."""
    Phi = lin.A
    return [i for i in range(len(Phi))
            if abs(Phi[i, i] - 1.0) < 1e-12 and not np.delete(Phi[i], i).any()
            and (not lin.names[i].startswith("delta") or not np.delete(Phi[:, i], i).any())]


def _settled_hover(w_o, w_i, omega_terms, estimator=None, plant="compiled"):
    """(diagram, context) of the hover cascade after 0.5 s: motors and holds at their
    hover values, on a period boundary."""
    from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, make_simulator, prime_sample_holds

    diagram, _, init = hover_cascade(w_o, w_i, omega_terms=omega_terms, estimator=estimator,
                                     plant=plant)
    sim = make_simulator(diagram, SAMPLED_LOOP_INTEGRATOR)
    ctx = sim.get_mutable_context()
    init(ctx)
    prime_sample_holds(diagram, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.5)
    return diagram, ctx


def cascade_spectrum(w_o, w_i=10.0, omega_terms=True, estimator=None):
    """Eigenvalues of the hover cascade's period map (module doc), with the attitude filter
    `estimator` (None: the raw IMU): a dict with the spectral radius, the eigenvalues
    (`mu`), the continuous-time equivalents of the non-zero ones, and the count of states
    and of deadbeat modes."""
    diagram, ctx = _settled_hover(w_o, w_i, omega_terms, estimator)
    R_at = rotation_blocks(ctx.get_continuous_state_vector().CopyToVector())[0]
    lin = period_map(diagram, ctx, OUTER_PERIOD, so3_offsets=(R_at,))
    keep = [i for i in range(len(lin.A)) if i not in _undriven(lin)]
    A = lin.A[np.ix_(keep, keep)]
    mu = np.linalg.eigvals(A)
    live = mu[np.abs(mu) > 1e-9]
    s = np.log(live.astype(complex)) / OUTER_PERIOD
    s = s[np.lexsort((s.imag, -s.real))]
    return {"w_o": float(w_o), "w_i": float(w_i), "ratio": float(w_i / w_o),
            "spectral_radius": float(np.max(np.abs(mu))), "stable": bool(np.max(np.abs(mu)) < 1),
            "states": len(keep), "deadbeat_modes": int(len(mu) - len(live)),
            "slowest": s[:6], "continuous_equivalents": s, "mu": mu}


def hover_mass_sensitivity(w_o=2.0, w_i=10.0, count=3):
    """The hover cascade's (on the Python plant) period map's `count` slowest eigenvalues
    and their derivatives with respect to the flown body's mass m [kg] (the controllers
    keep their model's): how far the loop's time scales move per kg of unmodelled payload
    (`eigenvalue_sensitivity`). A dict: `mu`, `dmu_dm` [1/kg], and for a check `diagram`,
    `context`, `group` (the mass's numeric parameter group, entry 0), `linearization` and
    its `so3_offsets`."""
    from cvdrake.analysis.linearize import eigenvalue_sensitivity, parameter_group

    diagram, ctx = _settled_hover(w_o, w_i, True, plant="python")
    plant = diagram.GetSubsystemByName("vehicle").GetSubsystemByName("core") \
        .GetSubsystemByName("rigid_body")
    group = parameter_group(diagram, plant)
    R_at = rotation_blocks(ctx.get_continuous_state_vector().CopyToVector())
    lin = period_map(diagram, ctx, OUTER_PERIOD, so3_offsets=tuple(R_at))
    mu, dmu = eigenvalue_sensitivity(diagram, ctx, OUTER_PERIOD, (group, 0), lin, count=count)
    return {"mu": mu, "dmu_dm": dmu, "diagram": diagram, "context": ctx, "group": group,
            "linearization": lin, "so3_offsets": tuple(R_at)}


class HoverEquilibrium:
    """The hover cascade at its equilibrium on a period boundary, in the reduced
    coordinates of its period map: `diagram`, `context` (at time `t0`), the full state
    `x_star` (continuous, then the discrete groups), `A` (the period map on the `keep`
    coordinates), `labels`, and the maps between a reduced perturbation z and a full state
    (`state_of(z)`, `reduced_of(x)`). Every rotation in the state (the body's and the
    samples the loop holds of it and of R_d) is perturbed as R* exp(hat(delta)); states
    that nothing drives (`_undriven`) and those that carry the time (the time of a loop's
    last sample, which moves at the equilibrium) are left out."""

    def __init__(self, w_o=2.0, w_i=10.0, omega_terms=True):
        diagram, ctx = _settled_hover(w_o, w_i, omega_terms)
        self.diagram, self.context, self.t0 = diagram, ctx, ctx.get_time()
        self._sizes = state_sizes(ctx)
        self.x_star = full_state(ctx)
        self.offsets = rotation_blocks(self.x_star, self._sizes)
        lin = period_map(diagram, ctx, OUTER_PERIOD, so3_offsets=self.offsets)
        drift = np.abs(self._advance(self.x_star) - self.x_star)
        moving = {j for j in range(len(lin.A))
                  if not lin.names[j].startswith("delta")
                  and drift[int(np.argmax(np.abs(lin.basis[:, j])))] > 1e-9}
        self.keep = [j for j in range(len(lin.A)) if j not in _undriven(lin)
                     and j not in moving]
        self.A = lin.A[np.ix_(self.keep, self.keep)]
        self.labels = [lin.names[j] for j in self.keep]
        basis = lin.basis[:, self.keep]
        self._blocks = {}  # rotation offset -> the reduced indices of its delta
        self._index = {}  # reduced index -> full index, the other coordinates
        for j, name in enumerate(self.labels):
            if name.startswith("delta"):
                offset = int(np.argmax(np.abs(basis[:, j]) > 0))
                block = min(o for o in self.offsets if o <= offset < o + 9) \
                    if any(o <= offset < o + 9 for o in self.offsets) else offset
                self._blocks.setdefault(block, []).append(j)
            else:
                self._index[j] = int(np.argmax(np.abs(basis[:, j])))

    def state_of(self, z):
        """The full state at the reduced perturbation `z` of x_star."""
        from cvdrake.so3 import exp

        z = np.asarray(z, float)
        x = self.x_star.copy()
        for o, js in self._blocks.items():
            x[o:o + 9] = (x[o:o + 9].reshape(3, 3) @ exp(z[js])).reshape(9)
        for j, i in self._index.items():
            x[i] += z[j]
        return x

    def reduced_of(self, x):
        """The reduced perturbation of the full state `x` from x_star."""
        from cvdrake.so3 import log

        z = np.zeros(len(self.keep))
        for o, js in self._blocks.items():
            z[js] = log(self.x_star[o:o + 9].reshape(3, 3).T @ x[o:o + 9].reshape(3, 3))
        for j, i in self._index.items():
            z[j] = x[i] - self.x_star[i]
        return z

    def _advance(self, x):
        from pydrake.systems.analysis import Simulator

        ctx = self.diagram.CreateDefaultContext()
        ctx.SetTimeStateAndParametersFrom(self.context)
        ctx.SetContinuousState(x[:self._sizes[0]])
        k = self._sizes[0]
        for i, size in enumerate(self._sizes[1:]):
            ctx.SetDiscreteState(i, x[k:k + size])
            k += size
        sim = Simulator(self.diagram, ctx)
        sim.Initialize()
        sim.AdvanceTo(self.t0 + OUTER_PERIOD)
        return full_state(sim.get_context())

    def step(self, z):
        """The reduced state one outer period after starting at `z` (the nonlinear sampled
        cascade, float)."""
        return self.reduced_of(self._advance(self.state_of(z)))


def rotation_blocks(x, sizes=None):
    """Where rotation matrices (9 entries, row-major) sit in a state vector, left to right,
    each inside one of the state's groups (`sizes`: their lengths in order, the continuous
    state's first, as `full_state` joins them; None: one group), so that entries of two
    groups never pass for one (a flag of 1 and zeros before an identity); ValueError where
    there is none."""
    sizes = [len(x)] if sizes is None else list(sizes)
    if sum(sizes) != len(x):
        raise ValueError(f"rotation_blocks: groups of {sum(sizes)} entries for a state of "
                         f"{len(x)}")
    offsets, start = [], 0
    for size in sizes:
        k, end = start, start + size
        while k <= end - 9:
            R = x[k:k + 9].reshape(3, 3)
            if np.allclose(R.T @ R, np.eye(3), atol=1e-9) and abs(np.linalg.det(R) - 1) < 1e-9:
                offsets.append(k)
                k += 9
            else:
                k += 1
        start = end
    if not offsets:
        raise ValueError("no rotation matrix found in the cascade's state")
    return tuple(offsets)


def state_sizes(context) -> list:
    """The lengths of a context's state groups in `full_state`'s order: the continuous
    state, then each discrete group."""
    return [context.get_continuous_state().size()] + [
        context.get_discrete_state(i).size() for i in range(context.num_discrete_state_groups())]


def _lyapunov_batch(task):
    """Worker task of `cascade_lyapunov`: V(z) and V(step(z)) - V(z) per sample."""
    w_o, w_i, P, zs = task
    eq = HoverEquilibrium(w_o, w_i)
    out = []
    for z in zs:
        try:
            z1 = eq.step(z)
            out.append((float(z @ P @ z), float(z1 @ P @ z1 - z @ P @ z)))
        except (RuntimeError, ValueError):  # a system refused the state: no decrease
            out.append((float(z @ P @ z), float("inf")))
    return out


def cascade_lyapunov(samples=10000, w_o=2.0, w_i=10.0, levels=(1e-6, 1e4), seed=0,
                     workers=None, scheduler=None, batch=250):
    """A quadratic Lyapunov function of the hover cascade and the largest sublevel set on
    which sampled states decrease it: P from the
    discrete Lyapunov equation A^T P A - P = -I of the period map A (reduced coordinates),
    V(z) = z^T P z; `samples` states with V log-uniform in `levels`, each stepped one outer
    period through the nonlinear sampled cascade (on dask: `map_tasks`), and c* = the
    smallest V of a sample whose V did not decrease (a sampled check, not a proof). Returns
    a dict (JSON-ready) with P's extremes, c*, the counts, per reduced coordinate the
    largest value inside {V <= c*} (sqrt(c* (P^-1)_jj), `extent`: reached together with
    other coordinates), and for the body's attitude [deg], body rates, position and
    velocity that bounding box and the largest perturbation of that coordinate alone
    (sqrt(c* / P_jj)) (`sampled_extent`), and the samples' V and dV."""
    from pydrake.math import RealDiscreteLyapunovEquation

    from cvdrake.analysis.campaign import map_tasks

    eq = HoverEquilibrium(w_o, w_i)
    n = len(eq.keep)
    P = RealDiscreteLyapunovEquation(eq.A, np.eye(n))
    P = 0.5 * (P + P.T)
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(P)  # z^T P z = |L^T z|^2
    u = rng.normal(size=(samples, n))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    c = np.exp(rng.uniform(np.log(levels[0]), np.log(levels[1]), samples))
    zs = np.linalg.solve(L.T, (u * np.sqrt(c)[:, None]).T).T
    tasks = [(w_o, w_i, P, zs[i:i + batch]) for i in range(0, samples, batch)]
    results = [r for chunk in map_tasks(_lyapunov_batch, tasks, workers=workers,
                                        scheduler=scheduler) for r in chunk]
    V = np.array([r[0] for r in results])
    dV = np.array([r[1] for r in results])
    bad = ~(dV < 0.0)
    c_star = float(V[bad].min()) if bad.any() else float(V.max())
    Pinv = np.linalg.inv(P)
    extent = {name: float(np.sqrt(c_star * Pinv[j, j])) for j, name in enumerate(eq.labels)}
    alone = {name: float(np.sqrt(c_star / P[j, j])) for j, name in enumerate(eq.labels)}
    # the body's coordinates in the continuous state: R (0-8), Omega, chi, v, motor speeds
    body = {"attitude_deg": ["delta1@x0", "delta2@x0", "delta3@x0"],
            "body_rate_rad_s": ["x9", "x10", "x11"], "position_m": ["x12", "x13", "x14"],
            "velocity_m_s": ["x15", "x16", "x17"]}
    physical = {}
    for kind, within in (("bounding_box", extent), ("alone", alone)):
        physical[kind] = {key: max(within[name] for name in names)
                          for key, names in body.items()}
        physical[kind]["attitude_deg"] = float(np.degrees(physical[kind]["attitude_deg"]))
    return {"states": n, "samples": int(samples), "levels": list(map(float, levels)),
            "sampled_extent": physical,
            "P_eigenvalues": [float(np.linalg.eigvalsh(P).min()),
                              float(np.linalg.eigvalsh(P).max())],
            "spectral_radius": float(np.max(np.abs(np.linalg.eigvals(eq.A)))),
            "c_star": c_star, "certified_by_all_samples": not bad.any(),
            "samples_inside": int(np.sum(V <= c_star)),
            "violations": int(bad.sum()), "extent": extent,
            "V": V.tolist(), "dV": dV.tolist()}


def simulate_offset(w_o, w_i=10.0, offset=(0.2, 0.0, 0.0), duration=12.0, omega_terms=True,
                    estimator=None):
    """Final position error [m] after `duration` s from `offset` (with the attitude filter
    `estimator`, or None), inf if the run diverges or a system stops it."""
    from cvdrake.diagrams.simulation import SAMPLED_LOOP_INTEGRATOR, make_simulator, prime_sample_holds

    _positive("simulate_offset", w_o=w_o, w_i=w_i, duration=duration)
    diagram, cascade, init = hover_cascade(w_o, w_i, offset, omega_terms, estimator)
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
    state = np.asarray(port.Eval(port.get_system().GetMyContextFromRoot(ctx)))
    chi = state[RIGID_BODY_STATE["chi"]]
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


def _split(mu, base):
    """(pairs (b, the live eigenvalue of `mu` matched to b) for each b of `base`, the
    others): a greedy matching, largest |b| first (it can only overstate a distance).
    ValueError if `mu` has fewer live eigenvalues than `base` has entries."""
    rest = list(mu[np.abs(mu) > 1e-9])
    if len(rest) < len(base):
        raise ValueError(f"the period map has {len(rest)} non-zero eigenvalues, fewer than "
                         f"the {len(base)} to match")
    matched = []
    for b in sorted(base, key=lambda z: -abs(z)):
        i = int(np.argmin(np.abs(np.array(rest) - b)))
        matched.append((b, rest.pop(i)))
    return matched, np.array(rest, complex)


def _predicted_modes(kind, k_P=None, k_I=None):
    """The filter's own error eigenvalues per outer period, in closed form (complementary:
    `error_modes`; MEKF: its steady Riccati solution), one pair per axis, those below 1e-9
    (deadbeat in the map) left out."""
    from cvdrake.attitude_filters import error_modes, steady_covariance
    from cvdrake.sensors import IMU_PERIOD

    steps = round(OUTER_PERIOD / IMU_PERIOD)
    if kind == "complementary":
        modes = error_modes(*_complementary_gains(k_P, k_I), IMU_PERIOD)
    else:
        modes = steady_covariance(*_mekf_tuning(), IMU_PERIOD)[2]
    per_period = np.repeat(modes.astype(complex) ** steps, 3)
    return per_period[np.abs(per_period) > 1e-9]  # the others are deadbeat in the map


def _own_modes(mu, base, predicted):
    """The eigenvalues `mu` of a cascade with a filter split against the filter-free ones
    `base` and the filter's closed-form modes `predicted`: (pairs (b, matched), pairs
    (predicted, found))."""
    matched, rest = _split(mu, base)
    return matched, _split(rest, predicted)[0]


def filter_spectra(w_o=2.0, w_i=10.0):
    """The hover cascade's period map without a filter and with each (module doc). Per
    filter: the spectral radius; `shift`, the largest move of a filter-free eigenvalue;
    `filter_modes`, the filter's own eigenvalues found in the map (per period) and
    `prediction_error`, their largest distance to the closed form; the continuous-time
    rates [1/s] of its attitude and bias modes against the inner (w_i) and outer (w_o)
    loops' (`time_scales`: the attitude mode's rate over w_i, w_o over the bias mode's
    rate); `slowest`, the cascade's slowest continuous equivalents; every estimator's
    `continuous_equivalents` (an array, for plots)."""
    w_o, w_i = _positive("filter_spectra", w_o=w_o, w_i=w_i)
    spectra = {"none": cascade_spectrum(w_o, w_i)}
    base = spectra["none"]["mu"][np.abs(spectra["none"]["mu"]) > 1e-9]
    out = {"none": {"spectral_radius": spectra["none"]["spectral_radius"],
                    "states": spectra["none"]["states"],
                    "slowest": spectra["none"]["slowest"][:4].tolist(),
                    "continuous_equivalents": spectra["none"]["continuous_equivalents"]}}
    for kind in ("complementary", "mekf"):
        spec = cascade_spectrum(w_o, w_i, estimator=hover_filter(kind))
        predicted = _predicted_modes(kind)
        matched, found = _own_modes(spec["mu"], base, predicted)
        rates = np.log(predicted.astype(complex)).real / OUTER_PERIOD
        attitude_rate, bias_rate = float(-rates.min()), float(-rates.max())
        out[kind] = {
            "spectral_radius": spec["spectral_radius"], "states": spec["states"],
            "shift": float(max(abs(a - b) for a, b in matched)),
            "filter_modes": sorted(float(abs(z)) for _, z in found),
            "prediction_error": float(max(abs(a - b) for a, b in found)),
            "attitude_mode_rate": attitude_rate, "bias_mode_rate": bias_rate,
            "time_scales": {"attitude_mode_over_inner": attitude_rate / w_i,
                            "outer_over_bias_mode": w_o / bias_rate},
            "slowest": spec["slowest"][:4].tolist(),
            "continuous_equivalents": spec["continuous_equivalents"]}
    return out


SWEEP_BIAS_ERROR = (0.01, -0.02, 0.015)
"""The initial error [rad/s] of the bias estimate in the sweep's runs (`filter-vs-raw`'s bias),
so that the filter's own modes are excited."""

SWEEP_POINTS = ((100.0, 30.0), (1000.0, 30.0), (1900.0, 30.0), (1990.0, 30.0),
                (2010.0, 30.0), (100.0, 1e5), (100.0, 1e6), (100.0, 3.7e6), (100.0, 3.9e6))
"""The (k_P [1/s], k_I [1/s^2]) of `filter_gain_sweep`: along k_P, then along k_I, across
the closed-form boundary (k_P h = 2 - k_I h^2 / 2 and k_I h^2 = 4 - 2 k_P h)."""


def filter_gain_sweep(points=SWEEP_POINTS, w_o=2.0, w_i=10.0, simulate=True, duration=3.0):
    """Per complementary-filter gain pair: the hover cascade's spectral radius, the one
    predicted (the filter-free radius or the closed-form filter modes', the larger),
    `mode_error` (the filter's own eigenvalues found in the map against the closed form,
    relative to max(1, |mu|)), the closed-form boundary through the point (k_P at its k_I,
    k_I at its k_P) and, with
    `simulate`, the final error [m] of a `duration` s run from 0.2 m off hover with the
    bias estimate off by SWEEP_BIAS_ERROR (inf when it diverges)."""
    from cvdrake.sensors import IMU_PERIOD

    w_o, w_i, duration = _positive("filter_gain_sweep", w_o=w_o, w_i=w_i, duration=duration)
    points = list(points) if isinstance(points, (list, tuple)) else None
    if not points or not all(isinstance(p, (list, tuple)) for p in points):
        raise ValueError("filter_gain_sweep: points must be a non-empty list of (k_P, k_I) "
                         "pairs")
    h = IMU_PERIOD
    free = cascade_spectrum(w_o, w_i)
    base = free["mu"][np.abs(free["mu"]) > 1e-9]
    out = []
    for point in points:
        if len(point) != 2 or not all(isinstance(v, (int, float)) for v in point):
            raise ValueError(f"filter_gain_sweep: each point must be (k_P, k_I), got {point!r}")
        k_P, k_I = point
        spec = cascade_spectrum(w_o, w_i, estimator=hover_filter("complementary", k_P, k_I))
        predicted = _predicted_modes("complementary", k_P, k_I)
        own = float(np.max(np.abs(predicted), initial=0.0))
        found = _own_modes(spec["mu"], base, predicted)[1]
        point = {"k_P": float(k_P), "k_I": float(k_I),
                 "spectral_radius": spec["spectral_radius"], "stable": spec["stable"],
                 "predicted_radius": max(free["spectral_radius"], own),
                 "mode_error": float(max(abs(a - b) / max(1.0, abs(a)) for a, b in found)),
                 "boundary_k_P": 2.0 / h - k_I * h / 2.0,
                 "boundary_k_I": (4.0 - 2.0 * k_P * h) / h ** 2}
        if simulate:
            point["final_error_m"] = simulate_offset(
                w_o, w_i, duration=duration,
                estimator=hover_filter("complementary", k_P, k_I, b0=SWEEP_BIAS_ERROR))
        out.append(point)
    return out
