"""The named analyses behind `cvdrake analyze NAME`: each computes a JSON-ready result and
its figures; `run_analysis(name, out=DIR)` writes the figures as PNG and `result.json`
(last), through `cvdrake.diagrams.results` (a locked directory, atomic files).

| name | what it checks |
|---|---|
| `attitude-eigenvalues` | exact C_R, (6.19), (6.23) at R = R_d: eigenvalues = roots of s^2 + k2 s + k1 per axis |
| `lyapunov-attitude` | dV/dt on 10^4 states: exact law, (6.19) with scalar and anisotropic K1, the printed V (6.14) |
| `lyapunov-body-rates` | Lemma 5.6.1: V = sum J_i x_i^2 along the body rates with drag (5.14) |
| `region-of-attraction-6.23` | (6.23) from rest at sampled attitudes: converged or not, against Lambda < 2 |
| `relative-degree` | car (3.7), C_V model (4.13)/(4.16) on a circle and the spline, failed rotor (5.4)-(5.9), x-y outer loop (7.19)-(7.20) |
| `cascade-hover` | the quadrotor cascade at hover: eigenvalues of the period map, time scales, and the outer-loop bandwidth sweep (about 2.5 min) |
| `lyapunov-fro` | the F_R,Omega controller g' = -K g, examples 1-5: V = alpha abs(g)^2 / 2 + abs(log E)^2 / 2 along the loop on 2000 tracking states each, g' = -K g by time jets, the reduced dynamics' dV_r/dt on g = 0 against its closed form, where V fails (about 10 s) |
| `cascade-filters` | the hover cascade closed on each attitude filter: its period map against the filter-free one and the filter's closed-form modes, time scales, and the complementary filter's gains swept to where the cascade is lost (about 20 s) |
| `lyapunov-cascade` | the hover cascade: V = z^T P z from the discrete Lyapunov equation of its period map, V's decrease over one period on 10^4 sampled states of the nonlinear loop (on dask), the largest sublevel set without a violation and its extent (about 1 min) |
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import dataclass
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cvdrake.diagrams.results import (  # noqa: E402
    output_directory,
    remove_listed_files,
    save_figure,
    write_json,
)

__all__ = ["Analysis", "analysis_names", "get_analysis", "run_analysis", "headline_rows",
           "HEARTBEAT_S"]

HEARTBEAT_S = 5.0
"""A running analysis says it is still at work this often (s) when asked for progress."""


@dataclass(frozen=True)
class Analysis:
    """A named analysis: `compute() -> (result dict, {stem: fn() -> Figure})`, a one-line
    `summary` and what of the thesis it checks (`thesis`)."""

    name: str
    summary: str
    compute: Callable[[], tuple]
    thesis: str = ""


_REGISTRY: dict[str, Analysis] = {}


def _register(name, summary, thesis=""):
    def add(fn):
        _REGISTRY[name] = Analysis(name, summary, fn, thesis)
        return fn
    return add


def analysis_names():
    return sorted(_REGISTRY)


def get_analysis(name):
    from cvdrake.diagrams.config import unknown_name

    try:
        return _REGISTRY[name]
    except KeyError:
        raise unknown_name("analysis", name, analysis_names(),
                           "cvdrake analyze --list") from None


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": float(value.real), "im": float(value.imag)}
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if np.isfinite(v) else str(v)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    return value


INLINE_LIST = 8  # a list of at most this many numbers is shown in full


def _number(value) -> str | None:
    """A number as a headline shows it (4 digits; a complex one, which `result.json` holds
    as {"re", "im"}, as a+bj); None for anything else."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return f"{value:.4g}"
    if isinstance(value, dict) and set(value) == {"re", "im"}:
        re_, im = float(value["re"]), float(value["im"])
        return f"{re_:.4g}" if im == 0.0 else f"{re_:.4g}{im:+.4g}j"
    return None


def _records(values) -> bool:
    """Whether `values` are dicts with the same fields, each field a number."""
    return all(isinstance(v, dict) and v.keys() == values[0].keys() and
               all(_number(x) is not None for x in v.values()) for v in values)


def headline_rows(result: dict, limit: int = 20) -> list:
    """(dotted key, shown value) of a result's headline numbers: every number (complex ones
    as a+bj), flag and string in full, a list of at most `INLINE_LIST` numbers inline, one
    of at most as many records with the same fields (e.g. modes: eigenvalue, damping, time
    constant) as one such list per field, a longer list or one of lists as its size; at
    most `limit` rows (the last one says how many more there are)."""
    rows = []

    def walk(value, key):
        shown = _number(value)
        if shown is not None:
            rows.append((key, shown))
        elif isinstance(value, dict):
            for k, v in value.items():
                if k not in ("analysis", "files", "wall_time_s"):
                    walk(v, f"{key}.{k}" if key else k)
        elif isinstance(value, list):
            numbers = [_number(v) for v in value]
            if len(value) <= INLINE_LIST and None not in numbers:
                rows.append((key, "[" + ", ".join(numbers) + "]"))
            elif 0 < len(value) <= INLINE_LIST and _records(value):
                for field in value[0]:
                    walk([v[field] for v in value], f"{key}.{field}")
            elif value and all(isinstance(v, list) for v in value):
                rows.append((key, f"({len(value)} x {len(value[0])})"))
            else:
                rows.append((key, f"({len(value)} entries)"))
        else:
            rows.append((key, str(value).lower() if isinstance(value, bool) or value is None
                         else str(value)))

    walk(result, "")
    if len(rows) > limit:
        rows = rows[:limit - 1] + [("...", f"{len(rows) - limit + 1} more")]
    return rows


@contextlib.contextmanager
def _heartbeat(name, say):
    """Call `say(line)` every HEARTBEAT_S seconds while the block runs."""
    import threading

    done = threading.Event()
    start = time.perf_counter()

    def beat():
        while not done.wait(HEARTBEAT_S):
            say(f"{name}: running, {time.perf_counter() - start:.0f} s")

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()


def run_analysis(name, out=None, plots=True, progress=None):
    """Compute analysis `name`; with `out`, write its figures and `result.json` there (the
    directory is checked and locked before the computation starts); with `progress` (a
    function of one line), say every HEARTBEAT_S seconds that it is still running. Returns
    the result dict (with `wall_time_s` and, with `out`, `files`)."""
    analysis = get_analysis(name)
    with contextlib.ExitStack() as stack:
        if out is not None:
            stack.enter_context(output_directory(out, "analysis"))
        start = time.perf_counter()
        with _heartbeat(name, progress) if progress else contextlib.nullcontext():
            result, figures = analysis.compute()
        result = _plain(result)
        result["analysis"] = name
        result["wall_time_s"] = time.perf_counter() - start
        if out is not None:
            remove_listed_files(out, "result.json")
            files = []
            if plots:
                for stem, make in figures.items():
                    save_figure(make(), os.path.join(out, stem + ".png"))
                    files.append(stem + ".png")
            result["files"] = files
            write_json(os.path.join(out, "result.json"), result)
    return result


# --- the analyses --------------------------------------------------------------------------

_GAINS = {"K1": [9.0, 16.0, 4.0], "K2": [6.0, 5.0, 3.0]}


@_register("attitude-eigenvalues", "exact C_R, (6.19), (6.23) linearised at R = R_d: "
           "eigenvalues against the roots of s^2 + k2 s + k1 per axis",
           thesis="Theorem 6.4.5 and (6.12): the designed error dynamics f'' + K2 f' + K1 f = 0")
def _attitude_eigenvalues():
    """Linearise the closed attitude loop of each law (the exact C_R law with Example 6.4.2,
    (6.19), (6.23)) at R = R_d, Omega = Omega_d by AutoDiffXd on the tangent space of SO(3),
    K1 = diag(9, 16, 4), K2 = diag(6, 5, 3). Result per law: the eigenvalues [1/s] (re, im),
    the modes and `max_error_to_designed` [1/s], the largest distance to the roots of
    s^2 + k2 s + k1 per axis (`designed_roots`)."""
    from cvdrake.analysis.attitude import attitude_eigenvalues, designed_roots
    from cvdrake.analysis.linearize import modes

    K1, K2 = np.diag(_GAINS["K1"]), np.diag(_GAINS["K2"])
    roots = designed_roots(K1, K2)
    result = {"gains": _GAINS, "designed_roots": roots, "laws": {}}
    evs = {}
    for law in ("exact", "6.19", "6.23"):
        ev, _ = attitude_eigenvalues(law, K1=K1, K2=K2)
        evs[law] = ev
        result["laws"][law] = {
            "eigenvalues": ev,
            "max_error_to_designed": float(np.max(np.abs(ev - roots))),
            "modes": [{"eigenvalue": m[0], "damping": m[1], "time_constant_s": m[2]}
                      for m in modes(ev)]}

    def figure():
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(roots.real, roots.imag, "ko", ms=12, mfc="none", label="s^2 + k2 s + k1")
        for marker, (law, ev) in zip("x+.", evs.items()):
            ax.plot(ev.real, ev.imag, marker, ms=9, label=law)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title("attitude loop at R = R_d: eigenvalues")
        return fig

    return result, {"eigenvalues": figure}


@_register("lyapunov-attitude", "dV/dt on 10^4 sampled states: exact law, (6.19) with scalar "
           "and anisotropic K1, the printed V (6.14)",
           thesis='Theorem 6.4.5, (6.14)-(6.15): ERRATA 15')
def _lyapunov_attitude():
    """dV/dt evaluated exactly (second-order jets in time through the law and V) on 10^4
    states sampled uniformly on SO(3) within Lambda < 2 sqrt 2, body and reference rates in
    balls: the exact law's V, (6.19)'s V with scalar and with anisotropic K1, and the printed
    V (6.14). Result per candidate: the fraction of states where dV/dt > 0, the largest
    dV/dt [1/s] and the smallest Lambda of a violation."""
    from cvdrake.analysis.lyapunov import check_attitude_candidate

    cases = {"exact (V = 1/2|f'|^2 + 1/2 f'K1 f)": ("exact", 9.0),
             "6.19 scalar k1 (V = k1/2|log E|^2 + 1/2|e_Omega|^2)": ("6.19", 9.0),
             "6.19 anisotropic K1 = diag(4, 9, 25)": ("6.19", np.diag([4.0, 9.0, 25.0])),
             "6.19 with the printed V (6.14)": ("6.19-printed", 9.0)}
    reports, result = {}, {"samples": 10000, "region": "Lambda(R, R_d) < 2 sqrt 2, |Omega| "
                           "< 2 rad/s, |Omega_d| < 1 rad/s, |u_d| < 1 rad/s^2", "cases": {}}
    for label, (name, K1) in cases.items():
        rep = check_attitude_candidate(name, K1=K1, K2=6.0, samples=10000)
        reports[label] = rep
        result["cases"][label] = rep.summary()

    def histograms():
        fig, axes = plt.subplots(len(reports), 1, figsize=(8, 2.4 * len(reports)))
        for ax, (label, rep) in zip(axes, reports.items()):
            ax.hist(rep.v_dot, bins=100, color="tab:blue")
            bad = rep.violations
            if bad.size:
                ax.hist(rep.v_dot[bad], bins=50, color="tab:red", label="violations")
                ax.legend(fontsize=8)
            ax.set_title(label, fontsize=9)
            ax.set_yscale("log")
        axes[-1].set_xlabel("dV/dt")
        fig.tight_layout()
        return fig

    def where():
        fig, ax = plt.subplots(figsize=(8, 4))
        for label, rep in reports.items():
            bad = rep.violations
            if bad.size:
                ax.plot(rep.lam[bad], rep.v_dot[bad], ".", ms=3, label=label)
        ax.set_xlabel("Lambda(R, R_d)")
        ax.set_ylabel("dV/dt > 0")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
        ax.set_title("where the candidates fail")
        fig.tight_layout()
        return fig

    return result, {"lyapunov_histograms": histograms, "lyapunov_violations": where}


@_register("lyapunov-body-rates", "Lemma 5.6.1: V = sum J_i x_i^2 along the body rates with "
           "rotor drag (5.14)",
           thesis='Lemma 5.6.1')
def _lyapunov_body_rates():
    """Lemma 5.6.1 on 10^4 sampled body rates: dV/dt of V = sum J_i x_i^2 along the body-rate
    dynamics with rotor drag (5.14), against -2 k_r |x|^2 (the largest difference, in the
    units of dV/dt, kg m^2 rad^2/s^3)."""
    from cvdrake.analysis.lyapunov import check_body_rate_drag

    rep = check_body_rate_drag()
    result = dict(rep.summary(), bound_error=rep.bound_error,
                  claim="dV/dt = -2 k_r |x|^2 with p_i = J_i")

    def figure():
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.hist(rep.v_dot, bins=100)
        ax.set_xlabel("dV/dt")
        ax.set_title("Lemma 5.6.1 on 10^4 body rates (|x| < 20 rad/s)")
        return fig

    return result, {"body_rates_histogram": figure}


@_register("region-of-attraction-6.23", "(6.23) from rest at 300 sampled attitudes: converged "
           "or not, against the claimed Lambda < 2",
           thesis='§6.6, Example 6.4.3: the claimed region of attraction Lambda < 2')
def _roa():
    """(6.23) from rest at 300 attitudes sampled on SO(3) (none within 0.01 of the singular set
    Lambda = 2), each run until it converges or fails, on the campaigns' dask engine: the
    verdicts, the largest converging and the smallest failing Lambda."""
    from cvdrake.analysis.lyapunov import region_of_attraction

    runs = region_of_attraction(samples=300)
    lam = np.array([r[0] for r in runs])
    ok = np.array([r[1] for r in runs])
    result = {"samples": len(runs),
              "largest_converged_lambda": float(lam[ok].max()) if ok.any() else None,
              "smallest_failed_lambda": float(lam[~ok].min()) if (~ok).any() else None,
              "converged_below_2": float(np.mean(ok[lam < 2])),
              "converged_above_2": float(np.mean(ok[lam >= 2])) if (lam >= 2).any() else None}

    def figure():
        fig, ax = plt.subplots(figsize=(8, 3))
        ax.plot(lam[ok], np.ones(ok.sum()), "g|", ms=20, label="converged")
        ax.plot(lam[~ok], np.zeros((~ok).sum()), "r|", ms=20, label="not converged")
        ax.axvline(2.0, color="k", ls="--", label="Lambda = 2")
        ax.set_yticks([0, 1])
        ax.set_yticklabels(["no", "yes"])
        ax.set_xlabel("Lambda(R(0), R_d)")
        ax.legend(fontsize=8)
        ax.set_title("(6.23): region of attraction by simulation")
        fig.tight_layout()
        return fig

    return result, {"region_of_attraction": figure}


@_register("relative-degree", "relative degrees and decoupling determinants: car (3.7), "
           "C_V (4.13)/(4.16), failed rotor (5.4)-(5.9), x-y outer loop (7.19)-(7.20)",
           thesis='(3.7), Lemma 4.4.3 and (4.19), (5.4)-(5.9), (7.19)-(7.20)')
def _relative_degree():
    """The vector relative degree, the decoupling determinant det D and the internal dynamics
    of the thesis' models by the symbolic engine of chapter 3: the car (3.7), the C_V model
    (4.13) with the outputs (4.16) on a circle and on the spline of §4.5, the failed-rotor
    quadrotor (5.4)-(5.9), and the x-y outer loop (7.19)-(7.20)."""
    from cvdrake.analysis import relative_degree as rd

    result = {"car": rd.car(), "cv_circle": rd.cv_extended("circle"),
              "cv_spline": rd.cv_extended("spline"), "failed_rotor": rd.failed_rotor(),
              "xy_outer_loop": rd.xy_outer_loop()}

    def det_map():
        tfl, _, at = rd.cv_tfl("circle")
        angles = np.radians(np.linspace(-89, 89, 90))
        det = np.zeros((len(angles), len(angles)))
        for i, pitch in enumerate(angles):
            for j, roll in enumerate(angles):
                x = at.copy()
                x[0], x[1] = roll, pitch
                det[i, j] = abs(np.linalg.det(tfl.decoupling_matrix(x)))
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.5))
        im = ax[0].pcolormesh(np.degrees(angles), np.degrees(angles), np.log10(det + 1e-12),
                              shading="auto")
        fig.colorbar(im, ax=ax[0], label="log10 |det D|")
        ax[0].set_xlabel("roll x1 [deg]")
        ax[0].set_ylabel("pitch x2 [deg]")
        ax[0].set_title("(4.13)/(4.16) on a circle: zero at roll +-90 deg,\n"
                        "unbounded at pitch +-90 deg", fontsize=9)
        x4 = np.radians(np.linspace(-80, 80, 161))
        v = np.linspace(-0.5, 1.0, 151)
        X4, V = np.meshgrid(x4, v)
        car = np.zeros_like(X4)
        car_tfl = rd.car_tfl()
        for i in range(X4.shape[0]):
            for j in range(X4.shape[1]):
                car[i, j] = abs(np.linalg.det(car_tfl.decoupling_matrix(
                    [1.0, 0.0, 1.5, X4[i, j], V[i, j] - 0.3, 0.0])))
        im = ax[1].pcolormesh(np.degrees(x4), v, np.log10(car + 1e-12), shading="auto")
        fig.colorbar(im, ax=ax[1], label="log10 |det D|")
        ax[1].set_xlabel("steering x4 [deg]")
        ax[1].set_ylabel("speed v + x5 [m/s]")
        ax[1].set_title("(3.7): the car, zero at v + x5 = 0", fontsize=9)
        fig.tight_layout()
        return fig

    return result, {"det_D_maps": det_map}


@_register("cascade-hover", "the quadrotor cascade at hover: period-map eigenvalues, time "
           "scales, and the outer-loop bandwidth sweep (with and without Omega_d terms)",
           thesis='§7 and §8.2.2: the inner loop "three to five times faster" than the outer')
def _cascade_hover():
    """The quadrotor cascade (motors, (6.19) at 1 kHz, the outer loop at 100 Hz) at hover,
    linearised as its 10 ms period map on AutoDiffXd: the multipliers and their continuous
    equivalents log(mu) / T [1/s], the slowest time scales of the loops [s] and their ratio,
    and the sweep of the outer bandwidth against the inner (with and without the Omega_d
    terms): where stability is lost, where convergence is fastest."""
    from cvdrake.analysis.cascade import bandwidth_sweep, cascade_spectrum

    nominal = cascade_spectrum(2.0, 10.0)  # the scenarios' gains: k_x = k_v = 4, k1 = 100
    slowest = nominal["slowest"][0]
    sweeps = {}
    for label, omega_terms in (("with Omega_d terms", True), ("without Omega_d terms", False)):
        points, lost = bandwidth_sweep(omega_terms=omega_terms)
        sweeps[label] = {"points": points, "largest_unstable_ratio": lost,
                         "smallest_stable_ratio": min(p["ratio"] for p in points
                                                      if p["stable"])}
    result = {
        "nominal": {"spectral_radius": nominal["spectral_radius"],
                    "stable": nominal["stable"],
                    "slowest_modes": nominal["slowest"],
                    "outer_time_constant_s": float(-1.0 / slowest.real),
                    "inner_time_constant_s": 0.1,
                    "time_scale_ratio": float(-1.0 / slowest.real / 0.1)},
        "sweeps": sweeps,
        "rule": "§7.1, Remark 7.1.1: the inner loop three to five times faster than the outer"}

    def eigen_map():
        s = nominal["continuous_equivalents"]
        fig, ax = plt.subplots(figsize=(7, 5))
        ax.plot(s.real, s.imag, "x")
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-120, 5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.set_title("hover cascade (k_x = k_v = 4, k1 = 100, k2 = 20): log(mu) / T")
        ax.grid(alpha=0.3)
        return fig

    def sweep_figure():
        fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
        for label, sweep in sweeps.items():
            r = [p["ratio"] for p in sweep["points"]]
            ax[0].plot(r, [p["spectral_radius"] for p in sweep["points"]], "o-", label=label)
            err = [min(p.get("final_error_m", np.nan), 10.0) for p in sweep["points"]]
            ax[1].semilogy(r, np.maximum(err, 1e-12), "o-", label=label)
        ax[0].axhline(1.0, color="k", ls="--")
        ax[0].set_ylabel("spectral radius of the\n10 ms period map")
        ax[1].set_ylabel("position error after 12 s\nfrom 0.2 m [m]")
        ax[1].set_xlabel("time-scale ratio w_inner / w_outer")
        for a in ax:
            a.axvspan(3, 5, color="g", alpha=0.1)
            a.legend(fontsize=8)
            a.grid(alpha=0.3)
        ax[0].set_title("the three-to-five rule, measured")
        fig.tight_layout()
        return fig

    return result, {"cascade_eigenvalues": eigen_map, "bandwidth_sweep": sweep_figure}


_CROSS_TERM_LIMIT = 2.785902114  # rad: the root of 8 sin(theta) = theta in (pi/2, pi)


@_register("lyapunov-fro", "the F_R,Omega controller g' = -K g (examples 1-5): a sampled "
           "Lyapunov check of alpha |g|^2 / 2 + |log E|^2 / 2 and of the reduced dynamics on g = 0",
           thesis="beyond the thesis (§8.2.1): the family F_R,Omega and a first controller")
def _lyapunov_fro():
    """For each F_R,Omega example (K = 5 1/s, alpha = 1 / K), on 2000 tracking states (angles
    up to 175 deg, body rates up to 2 rad/s, reference rates and accelerations up to 1):
    dV/dt of V = alpha |g|^2 / 2 + |log E|^2 / 2 along the closed loop, by time jets through
    the plant. Result keys: per example, `violations` (samples where dV/dt > 1e-9 (1 + V))
    and `first_violation_deg` (the smallest angle of one, none without); `exactness_error`,
    the largest |g' + K g| / (1 + |g|) over all (g' from the jets, a differentiation
    independent of the controller's AutoDiffXd); `reduced_rate_error`, the largest error of
    dV_r/dt on g = 0 against the closed form (-theta^2 for 1, 2, 5; -2 theta sin theta for
    3, 4); `cross_term_limit_deg`, where 8 sin theta = theta (beyond it the cross term can
    win for 3 and 4); then `examples`, each example's full report (`max_v_dot`: the
    largest dV/dt itself, not over V as in the figure; `a2_fails`: samples skipped where
    A2 fails)."""
    from cvdrake.analysis.lyapunov import check_fro

    reports = {name: check_fro(name, samples=2000) for name in "12345"}
    traces = {name: {k: np.array(r.pop(k)) for k in ("angle_deg", "V", "v_dot")}
              for name, r in reports.items()}
    result = {
        "violations": {f"example {n}": r["violations"] for n, r in reports.items()},
        "first_violation_deg": {f"example {n}": r["min_angle_of_violation_deg"]
                                for n, r in reports.items()},
        "exactness_error": max(r["exactness_error"] for r in reports.values()),
        "reduced_rate_error": max(r["reduced_rate_error"] for r in reports.values()),
        "cross_term_limit_deg": float(np.degrees(_CROSS_TERM_LIMIT)),
        "examples": {f"example {n}": r for n, r in reports.items()}}

    def figure():
        fig, ax = plt.subplots(figsize=(8, 4.8))
        for name, t in traces.items():
            rate = t["v_dot"] / np.maximum(t["V"], 1e-300)
            (dots,) = ax.plot(t["angle_deg"], rate, ".", ms=2, label=f"example {name}: "
                              f"{reports[name]['violations']} violations (x)")
            bad = t["v_dot"] > 1e-9 * (1 + np.abs(t["V"]))
            ax.plot(t["angle_deg"][bad], rate[bad], "x", ms=6, mew=1.5,
                    color=dots.get_color())
        ax.axhline(0.0, color="k", lw=0.5)
        ax.axvline(np.degrees(_CROSS_TERM_LIMIT), color="r", ls="--", lw=0.8,
                   label=f"8 sin(theta) = theta ({np.degrees(_CROSS_TERM_LIMIT):.1f} deg)")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.set_xlabel("attitude error angle theta [deg]")
        ax.set_ylabel("(dV/dt) / V [1/s]  (x: V does not decrease, in its example's colour)")
        ax.set_title("F_R,Omega controllers: V = |g|^2 / (2K) + |log E|^2 / 2 along the loop")
        ax.legend(fontsize=7, loc="lower left")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig

    return result, {"lyapunov_fro": figure}


@_register("cascade-filters", "the hover cascade closed on an attitude filter: period-map "
           "eigenvalues against the filter-free ones and the filter's closed form, time scales, "
           "and the complementary filter's gain sweep",
           thesis="beyond the thesis (§8.2.4): the controllers with a geometric filter")
def _cascade_filters():
    """The hover cascade of `cascade-hover` (k_x = k_v = 4, k1 = 100, k2 = 20) with the
    complementary filter (k_P = 100 1/s, k_I = 30 1/s^2) or the MEKF (Table 4.1 sensors,
    bias walk 1e-4 rad/s/sqrt(s), at its steady gain) between the IMU and the inner loop,
    linearised as its 10 ms period map; and the complementary filter's (k_P, k_I) swept
    across the closed-form boundary of its error dynamics, each point checked by its
    spectral radius and by a 3 s run from 0.2 m off hover with the bias estimate off by
    (0.01, -0.02, 0.015) rad/s. Result keys, per estimator (none, complementary, mekf):
    `spectral_radius` of the map; `eigenvalue_shift`, the largest move of a filter-free
    eigenvalue (|delta mu|); `filter_mode_error`, the largest distance of the filter's own
    eigenvalues in the map to the closed form (`error_modes`, or the MEKF's Riccati gain);
    `attitude_mode_rate`, `bias_mode_rate` [1/s], the filter modes' rates -ln|mu| / T. The
    sweep: `unstable_points` (k_P, k_I), `boundary_k_P` [1/s] at k_I = 30 and
    `boundary_k_I` [1/s^2] at k_P = 100 (closed form), `largest_mode_error` over the
    stable points (relative to max(1, |mu|)), `final_error_m` of the runs (stable,
    unstable: the largest and the smallest); then `spectra` and `sweep`, every number per
    estimator and per point (`sweep[i].predicted_radius`: the larger of the filter-free
    radius and the closed-form filter modes')."""
    from cvdrake.analysis.cascade import filter_gain_sweep, filter_spectra

    spectra = filter_spectra()
    equivalents = {k: spectra[k].pop("continuous_equivalents") for k in spectra}
    sweep = filter_gain_sweep()
    stable = [p for p in sweep if p["stable"]]
    lost = [p for p in sweep if not p["stable"]]
    filters = ("complementary", "mekf")
    result = {
        "spectral_radius": {k: spectra[k]["spectral_radius"] for k in spectra},
        "eigenvalue_shift": {k: spectra[k]["shift"] for k in filters},
        "filter_mode_error": {k: spectra[k]["prediction_error"] for k in filters},
        "attitude_mode_rate": {k: spectra[k]["attitude_mode_rate"] for k in filters},
        "bias_mode_rate": {k: spectra[k]["bias_mode_rate"] for k in filters},
        "unstable_points": "; ".join(f"({p['k_P']:g}, {p['k_I']:g})" for p in lost),
        "boundary_k_P": next(p["boundary_k_P"] for p in sweep if p["k_I"] == 30.0),
        "boundary_k_I": next(p["boundary_k_I"] for p in sweep if p["k_P"] == 100.0),
        "largest_mode_error": max(p["mode_error"] for p in stable),
        "final_error_m": {"stable_largest": max(p["final_error_m"] for p in stable),
                          "unstable_smallest": min(p["final_error_m"] for p in lost)},
        "spectra": spectra, "sweep": sweep}

    def eigen_map():
        kinds = (("none", "x", "no filter"), ("complementary", "+", "complementary"),
                 ("mekf", "1", "MEKF"))
        fig, ax = plt.subplots(figsize=(7, 5))
        inset = ax.inset_axes([0.08, 0.55, 0.35, 0.35])
        for kind, marker, label in kinds:
            s = equivalents[kind]
            ax.plot(s.real, s.imag, marker, ms=9, label=label)
            inset.plot(s.real, s.imag, marker, ms=8)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlim(-130, 5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [rad/s]")
        ax.set_title("hover cascade with an attitude filter: log(mu) / T")
        ax.legend(fontsize=8, loc="upper right")
        ax.grid(alpha=0.3)
        inset.set_xlim(-3, 0.1)
        inset.set_ylim(-1.5, 1.5)
        inset.set_title("slowest modes (bias estimation near 0)", fontsize=8)
        inset.grid(alpha=0.3)
        return fig

    def sweep_figure():
        fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
        for a, fixed, value, free, label in (
                (ax[0], "k_I", 30.0, "k_P", "k_P [1/s] at k_I = 30 1/s^2"),
                (ax[1], "k_P", 100.0, "k_I", "k_I [1/s^2] at k_P = 100 1/s")):
            line = [p for p in sweep if p[fixed] == value]
            x = [p[free] for p in line]
            rate = [np.log(p["spectral_radius"]) / 0.01 for p in line]
            a.plot(x, rate, "o", label="period map (AutoDiffXd)")
            a.plot(x, [np.log(p["predicted_radius"]) / 0.01 for p in line], "k+", ms=12,
                   label="closed form: the filter-free radius or\nthe filter's modes, the larger")
            edge = line[0]["boundary_" + free]
            a.axvline(edge, color="r", ls="--", label=f"boundary {free} = {edge:.4g}")
            a.axhline(0.0, color="k", lw=0.5)
            a.set_xscale("log")
            a.set_yscale("symlog", linthresh=0.01)
            a.set_ylim(top=3.0 * max(max(rate), 0.01))  # the unstable points inside
            a.set_xlabel(label)
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=8, loc="upper left")
        ax[0].set_ylabel("slowest mode's growth rate ln(rho) / T [1/s]\n(rho: spectral radius, "
                         "T = 10 ms; > 0: lost)")
        fig.suptitle("complementary filter gains: where the hover cascade is lost")
        fig.tight_layout()
        return fig

    return result, {"filter_eigenvalues": eigen_map, "filter_gain_sweep": sweep_figure}


@_register("lyapunov-cascade", "the hover cascade: V = z^T P z (A^T P A - P = -I of its period "
           "map), its decrease over one period on 10^4 sampled states, the largest sublevel "
           "set without a violation and its extent",
           thesis='§8.2.2: the stability of the cascade system')
def _lyapunov_cascade():
    """V = z^T P z on the hover cascade's 70 reduced states, P from A^T P A - P = -I of its
    10 ms period map, stepped once through the nonlinear sampled loop from 10^4 states (on
    dask): c*, the largest V below which V decreases on every sample, the samples that do
    not decrease, and the extent of {V <= c*} in attitude [deg] and position [m]."""
    from cvdrake.analysis.cascade import cascade_lyapunov

    report = cascade_lyapunov(10000)
    V, dV = np.array(report.pop("V")), np.array(report.pop("dV"))
    report.pop("extent")

    def figure():
        fig, ax = plt.subplots(figsize=(8, 4.5))
        down = dV < 0
        ax.loglog(V[down], -dV[down], ".", ms=2, color="tab:green", label="V decreases")
        ax.loglog(V[~down], np.where(np.isfinite(dV[~down]), dV[~down], V[~down]), "x",
                  ms=3, color="tab:red", label="V does not decrease")
        ax.axvline(report["c_star"], color="k", ls="--", label=f"c* = {report['c_star']:.3g}")
        ax.set_xlabel("V(z) = z^T P z")
        ax.set_ylabel("|V(z+) - V(z)| over one 10 ms period")
        ax.set_title(f"hover cascade: {report['samples']} sampled states, "
                     f"{report['violations']} without decrease")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return fig

    return report, {"lyapunov_cascade": figure}
