"""The analysis `loop-margins`: gain, phase and delay margins and sensitivity peaks of the
attitude loop (broken at the torque it holds) and of the hover cascade's outer loop (broken
at the thrust and attitude command it holds), for each controller of the comparison, with
their checks in the time domain."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from cvdrake.analysis.catalogue import analysis

_CHANNELS = {"attitude": (1, 2, 3), "outer": (0, 1, 2)}  # the loops' computed channels
_CHECKED = {"attitude": 1, "outer": 1}  # the channel checked in the time domain: roll


@analysis("loop-margins", "gain, phase and delay margins, |S| and |T| peaks of the attitude "
          "loop and of the hover cascade's outer loop, broken where they hold a command, "
          "for each compared controller, checked in the time domain",
          thesis="beyond the thesis: the robustness §7 and §8.2.2's loops leave unstated")
def _loop_margins():
    """For each controller of `cvdrake.diagrams.baselines.CONTROLLERS` on the quadrotor at
    hover (motors, mixer, sensors; no noise): the attitude loop broken at its held torque
    (1 kHz; each axis with the others closed) and the cascade broken at its outer loop's
    held command (100 Hz; thrust, roll and pitch command). Per channel: gain margin (a
    ratio and dB) at its phase-crossover frequency [rad/s], phase margin [deg] at the gain
    crossover [rad/s], delay margin [s and periods] and max |S|, max |T|
    (`cvdrake.analysis.margins`); the attitude loops' delay margins against the one sample
    (1 ms) of delay they carry. Checks: the nonlinear loop with the roll channel's gain at
    0.9, 1 and 1.1 times its margin decays, holds and grows, at the phase-crossover
    frequency; a delay of 0.9 and 1.1 times the delay margin keeps and loses the linear
    loop's stability. About 3 minutes."""
    from cvdrake.analysis.margins import (attitude_loop, delay_check, gain_check,
                                          loop_margins, outer_loop)
    from cvdrake.diagrams.baselines import CONTROLLERS, controller_tables
    from cvdrake.diagrams.vehicles import make_vehicle

    body = make_vehicle("quadrotor").body
    result = {"vehicle": "quadrotor", "controllers": {}}
    curves = {}
    for name in CONTROLLERS:
        tables = controller_tables(name, body)
        entry = {}
        for loop_name, make in (("attitude", attitude_loop), ("outer", outer_loop)):
            loop = make(tables)
            channels = {}
            for i in _CHANNELS[loop_name]:
                margins = loop_margins(loop, i)
                channels[loop.channels[i]] = margins.as_dict()
                if i == _CHECKED[loop_name]:
                    w = np.logspace(-1, np.log10(np.pi / loop.period) - 1e-9, 1500)
                    curves[(name, loop_name)] = (w, loop.frequency_response(i, w), margins)
                    checked = loop.channels[i]
                    gains = gain_check(loop, i, margins, duration=(
                        None if loop_name == "attitude"
                        else 10 * 2 * np.pi / margins.phase_crossover))
                    delays = delay_check(loop, i, margins)
            entry[loop_name] = {
                "period_s": loop.period, "channels": channels,
                "checked_channel": checked, "gain_check": gains, "delay_check": delays,
                "checks_pass": bool(
                    gains[0]["growth"] < 0 < gains[-1]["growth"]
                    and abs(gains[1]["frequency"] / gains[1]["predicted_frequency"] - 1) < 0.1
                    and delays[0]["spectral_radius"] < 1 < delays[-1]["spectral_radius"])}
        entry["attitude"]["least_delay_margin_samples"] = float(min(
            c["delay_margin_periods"] for c in entry["attitude"]["channels"].values()))
        result["controllers"][name] = entry
    summary = {}
    for name, entry in result["controllers"].items():
        roll, command = (entry["attitude"]["channels"]["roll torque"],
                         entry["outer"]["channels"]["roll command"])
        summary[name] = {
            "attitude_roll": f"GM {roll['gain_margin_db']:.1f} dB, PM "
                             f"{roll['phase_margin']:.1f} deg, DM "
                             f"{roll['delay_margin'] * 1e3:.1f} ms",
            "outer_roll": f"GM {command['gain_margin']:.2f} (down to "
                          f"{command['lower_gain_margin']:.2f}), PM "
                          f"{command['phase_margin']:.1f} deg, DM "
                          f"{command['delay_margin']:.3f} s"}
    checks = all(entry[loop]["checks_pass"] for entry in result["controllers"].values()
                 for loop in ("attitude", "outer"))
    result = {"all_checks_pass": checks, "carried_delay_samples": 1, "summary": summary,
              **result}

    def bode():
        fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex="col")
        for col, loop_name in enumerate(("attitude", "outer")):
            for name in CONTROLLERS:
                w, L, m = curves[(name, loop_name)]
                line, = ax[0, col].loglog(w, np.abs(L), label=name)
                ax[1, col].semilogx(w, np.degrees(np.unwrap(np.angle(L))) % 360 - 360,
                                    color=line.get_color())
                ax[0, col].plot(m.gain_crossover, 1.0, "o", color=line.get_color())
                if np.isfinite(m.gain_margin):
                    ax[1, col].plot(m.phase_crossover, -180.0, "s", color=line.get_color())
            ax[0, col].axhline(1.0, color="k", lw=0.6)
            ax[1, col].axhline(-180.0, color="k", lw=0.6)
            ax[0, col].set_title(f"{loop_name} loop, roll channel "
                                 f"({'torque, 1 kHz' if col == 0 else 'command, 100 Hz'})")
            ax[0, col].set_ylabel("|L|")
            ax[1, col].set_ylabel("phase of L [deg]")
            ax[1, col].set_xlabel("frequency [rad/s]")
            ax[1, col].set_ylim(-360, 0)
            for a in ax[:, col]:
                a.grid(alpha=0.3, which="both")
            ax[0, col].legend(fontsize=8)
        fig.suptitle("Loop transfer broken at the held command (o: gain crossover, "
                     "s: phase crossover)")
        return fig

    def nyquist():
        fig, ax = plt.subplots(1, 2, figsize=(11, 5))
        for col, loop_name in enumerate(("attitude", "outer")):
            for name in CONTROLLERS:
                _, L, _ = curves[(name, loop_name)]
                ax[col].plot(L.real, L.imag, label=name)
                ax[col].plot(L.real, -L.imag, ls=":", lw=0.8, color=ax[col].lines[-1].get_color())
            ax[col].plot(-1, 0, "k+", ms=12)
            circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
            ax[col].plot(circle.real, circle.imag, "k", lw=0.4)
            ax[col].set_xlim(-2.5, 1.0)
            ax[col].set_ylim(-2.0, 2.0)
            ax[col].set_aspect("equal")
            ax[col].set_xlabel("Re L")
            ax[col].set_ylabel("Im L")
            ax[col].set_title(f"{loop_name} loop, roll channel")
            ax[col].grid(alpha=0.3)
            ax[col].legend(fontsize=8)
        fig.suptitle("Nyquist: distance to -1 (the unit circle for reference)")
        return fig

    def sensitivity():
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
        for col, loop_name in enumerate(("attitude", "outer")):
            for name in CONTROLLERS:
                w, L, _ = curves[(name, loop_name)]
                line, = ax[col].loglog(w, np.abs(1 / (1 + L)), label=f"{name}: |S|")
                ax[col].loglog(w, np.abs(L / (1 + L)), ls="--", color=line.get_color(),
                               label=f"{name}: |T|")
            ax[col].axhline(1.0, color="k", lw=0.6)
            ax[col].set_xlabel("frequency [rad/s]")
            ax[col].set_title(f"{loop_name} loop, roll channel")
            ax[col].grid(alpha=0.3, which="both")
            ax[col].legend(fontsize=7)
        ax[0].set_ylabel("|S| = |1/(1 + L)|, |T| = |L/(1 + L)|")
        return fig

    return result, {"bode": bode, "nyquist": nyquist, "sensitivity": sensitivity}
