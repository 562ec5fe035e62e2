"""The `cvdrake` command: list and run the named scenarios, and run the analyses.

    cvdrake --version
    cvdrake list
    cvdrake run NAME [--out DIR] [--config FILE.toml] [--set key=value ...] [--seed N]
                     [--duration S] [--max-wall S] [--no-plots] [--print-config]
    cvdrake analyze NAME [--out DIR] [--no-plots]
    cvdrake analyze --list
    cvdrake campaign NAME|FILE.toml [--out DIR] [--runs N] [--workers K | --scheduler ADDR]
                     [--seed S] [--resume] [--batch N] [--keep-logs K,...|worst:K]
                     [--no-plots]
    cvdrake campaign --list
    cvdrake replay DIR [--open] [--port P] [--screenshot FILE.png] [--at S]

Exit status and messages (always one line on stderr, never a traceback):
- 0: the run finished with status "ok", or "unsettled" (a metric limit missed by a run
  shorter than the scenario's settling horizon), then with the line
  `cvdrake: warning: NAME unsettled: ...`;
- 1: the run stopped or diverged: `cvdrake: NAME stopped at t = 0.31 s: ...` or
  `cvdrake: NAME diverged ...`; with `--out` its log.npz (what ran) and summary.json
  (status, reason) are written. An unexpected internal failure also exits 1, with
  `cvdrake: internal error: TYPE: message`;
- 2: bad input (command line, config, seed, output directory), refused before the run
  starts: `cvdrake: error: ...`; a failure once a simulation has started is the run's
  (status "stopped", exit 1), never bad input;
- 130: interrupted (Ctrl-C), 143: terminated (SIGTERM), with the same cleanup: no partial
  or temporary file is left (a campaign keeps its runs.csv of the runs done, for
  `--resume`).

`--max-wall S` bounds the wall-clock time of a run (default 1800 s). Set the environment
variable CVDRAKE_DEBUG=1 to get the full traceback of an internal error instead.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import sys
import threading

__all__ = ["main"]

_MAX_LINE = 2000


class _UsageError(Exception):
    """A command line argparse refuses."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (raised, so that `main` prints them its way)."""

    def error(self, message):
        from cvdrake.diagrams.config import brief

        raise _UsageError(re.sub(r"'([^']{60,})'", lambda m: f"'{brief(m.group(1))}'", message))


def _parser() -> argparse.ArgumentParser:
    from cvdrake import __version__
    from cvdrake.diagrams.monitor import DEFAULT_WALL_BUDGET_S

    parser = _Parser(
        prog="cvdrake",
        description="Nonlinear and geometric controllers for rigid-body vehicles, on Drake.",
    )
    parser.add_argument("--version", action="version", version=f"cvdrake {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="name the scenarios")
    run = sub.add_parser("run", help="run a scenario")
    run.add_argument("name", help="scenario name (see `cvdrake list`)")
    run.add_argument("--out", metavar="DIR", help="write summary.json, log.npz and figures here")
    run.add_argument("--config", metavar="FILE.toml", help="config overrides from a TOML file")
    run.add_argument("--set", metavar="key=value", action="append", default=[],
                     help="override one config value (TOML syntax), repeatable")
    run.add_argument("--seed", type=int, default=0, help="seed of every noise source (default 0)")
    run.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    run.add_argument("--max-wall", type=float, metavar="S", default=DEFAULT_WALL_BUDGET_S,
                     help=f"stop the run after S seconds of wall time (default "
                          f"{DEFAULT_WALL_BUDGET_S:g})")
    run.add_argument("--no-plots", action="store_true", help="skip figures and diagram pictures")
    run.add_argument("--print-config", action="store_true",
                     help="print the resolved config as TOML and exit")
    analyze = sub.add_parser("analyze", help="run an analysis (linearisation, Lyapunov "
                             "checks, relative degrees)")
    analyze.add_argument("name", nargs="?", help="analysis name (see `cvdrake analyze --list`)")
    analyze.add_argument("--list", action="store_true", help="name the analyses")
    analyze.add_argument("--out", metavar="DIR", help="write result.json and figures here")
    analyze.add_argument("--no-plots", action="store_true", help="skip the figures")
    campaign = sub.add_parser("campaign", help="many runs of a scenario on dask "
                              "(Monte-Carlo, sweeps, seeds)")
    campaign.add_argument("name", nargs="?", help="a built-in campaign (see `cvdrake "
                          "campaign --list`) or a campaign FILE.toml")
    campaign.add_argument("--list", action="store_true", help="name the built-in campaigns")
    campaign.add_argument("--out", metavar="DIR", help="write runs.csv, summary.json and "
                          "figures here")
    campaign.add_argument("--runs", type=int, metavar="N", help="number of runs (default the "
                          "campaign's)")
    campaign.add_argument("--workers", type=int, metavar="K", help="local worker processes "
                          "(default one per core)")
    campaign.add_argument("--scheduler", metavar="ADDR", help="a running dask scheduler "
                          "(tcp://HOST:PORT) instead of local workers")
    campaign.add_argument("--seed", type=int, metavar="S", help="the campaign's seed "
                          "(default the campaign's)")
    campaign.add_argument("--resume", action="store_true", help="keep the runs already in "
                          "DIR/runs.csv and run the rest")
    campaign.add_argument("--batch", type=int, metavar="N", help="runs per task (default: "
                          "about four tasks per worker, at most 50 runs, 1000 where the "
                          "scenario runs batches)")
    campaign.add_argument("--keep-logs", metavar="K,...", help="write the runs K,... (their "
                          "indices; or worst:K[:METRIC], the K worst: not ok first, then the "
                          "largest METRIC, default the scenario's first with a limit) again "
                          "on their own into DIR/runs/K: log, replay, figures")
    campaign.add_argument("--no-plots", action="store_true", help="skip the figures")
    replay = sub.add_parser("replay", help="write a run's 3-D replay (replay.html) again from "
                            "its log.npz, show it in a browser, or take its picture")
    replay.add_argument("dir", metavar="DIR", help="a run's output directory (cvdrake run "
                        "--out DIR)")
    replay.add_argument("--open", action="store_true", help="serve DIR on a loopback port "
                        "and print the page's URL (Ctrl-C stops)")
    replay.add_argument("--port", type=int, default=0, metavar="P",
                        help="the loopback port for --open (default: a free one)")
    replay.add_argument("--screenshot", metavar="FILE.png", help="a picture of the replay "
                        "in headless Chromium")
    replay.add_argument("--at", type=float, metavar="S", default=None,
                        help="the replay's instant [s] the screenshot shows (default 1 s in)")
    return parser


def _replay(args) -> int:
    from cvdrake.diagrams.config import ConfigError
    from cvdrake.diagrams.runner import replay_run

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port must be in [0, 65535], got {args.port}")
    info = replay_run(args.dir)
    page = os.path.join(args.dir, "replay.html")
    print(f"{page}: {info['frames']} frames at {info['fps']:.4g} per second, "
          f"{info['bytes'] / 1e6:.2f} MB")
    if args.screenshot:
        from cvdrake.diagrams.browser import BrowserError, capture_replay

        if args.at is not None and not args.at >= 0:
            raise ConfigError(f"--at must be a time >= 0 s, got {args.at}")
        try:
            shot = capture_replay(page, args.screenshot, at=args.at)
        except BrowserError as err:
            raise ConfigError(f"screenshot: {err}") from None
        print(f"{args.screenshot}: the replay at t = {shot.time:.3g} s")
    if args.open:
        _serve(args.dir, args.port)
    return 0


def _serve(directory: str, port: int):
    """Serve `directory` on 127.0.0.1 until Ctrl-C."""
    import functools
    import http.server

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    handler = functools.partial(Quiet, directory=directory)
    with http.server.ThreadingHTTPServer(("127.0.0.1", port), handler) as server:
        print(f"serving http://127.0.0.1:{server.server_address[1]}/replay.html "
              "(Ctrl-C stops)", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            print("stopped serving")


def _analyze(args) -> int:
    from cvdrake.analysis.catalogue import (
        analysis_names,
        get_analysis,
        headline_rows,
        run_analysis,
    )
    from cvdrake.diagrams.config import ConfigError

    if args.list:
        names = analysis_names()
        width = max(len(n) for n in names)
        for name in names:
            print(f"{name:<{width}}  {get_analysis(name).summary}")
        return 0
    if not args.name:
        raise ConfigError("analyze needs an analysis name or --list")
    result = run_analysis(args.name, out=args.out, plots=not args.no_plots,
                          progress=lambda line: print(line, file=sys.stderr, flush=True))
    rows = headline_rows(result)
    print(f"{args.name}: computed in {result['wall_time_s']:.1f} s")
    width = max((len(k) for k, _ in rows), default=0)
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
    if args.out:
        print(f"results in {args.out}/ ({', '.join(result['files'] + ['result.json'])}; "
              "the full result in result.json)")
    else:
        print("(--out DIR writes the full result to DIR/result.json, with the figures)")
    return 0


def _indices(text):
    """The runs of --keep-logs: indices K,... or worst:K[:METRIC] (`WorstRuns`);
    ConfigError on anything else."""
    from cvdrake.analysis.campaign import WorstRuns
    from cvdrake.diagrams.config import ConfigError

    if text is None:
        return ()
    if text.startswith("worst"):
        return WorstRuns.parse(text)
    try:
        return tuple(int(k) for k in text.split(","))
    except ValueError:
        raise ConfigError(f"--keep-logs takes run indices K,K,... or worst:K[:METRIC], got "
                          f"{text!r}") from None


def _campaign(args) -> int:
    from cvdrake.analysis.campaign import campaign_from_table, run_campaign
    from cvdrake.analysis.campaigns import campaign_names, get_campaign, load_campaign
    from cvdrake.diagrams.config import ConfigError

    if args.list:
        names = campaign_names()
        width = max(len(n) for n in names)
        for name in names:
            c = get_campaign(name)
            print(f"{name:<{width}}  {c.scenario}, {c.size} runs: {c.summary}")
        return 0
    if not args.name:
        raise ConfigError("campaign needs a campaign name or FILE.toml, or --list")
    campaign = load_campaign(args.name)
    changes = {k: v for k, v in (("runs", args.runs), ("seed", args.seed)) if v is not None}
    if changes:  # through the table, so the new values are checked like a file's
        campaign = campaign_from_table({**campaign.as_table(), **changes})
    result = run_campaign(campaign, out=args.out, workers=args.workers,
                          scheduler=args.scheduler, resume=args.resume,
                          batch=args.batch, plots=not args.no_plots,
                          keep_logs=_indices(args.keep_logs))
    s = result.summary
    where = f"on {s['workers']} workers" if s["workers"] else "(all of them done before)"
    print(f"{campaign.name}: {s['runs']} runs of {campaign.scenario}, {s['executed']} run "
          f"now in {s['wall_time_s']:.1f} s {where}; "
          + ", ".join(f"{n} {k}" for k, n in sorted(s["statuses"].items())))
    if s.get("feasible"):
        yes, no = s["feasible"]["yes"], s["feasible"]["no"]
        print(f"  feasible on the vehicle's actuators: {yes} of {yes + no} runs that say")
    width = max((len(k) for k in s["metrics"]), default=0)
    for key, stats in s["metrics"].items():
        print(f"  {key:<{width}}  median {stats['median']:.4g}  [q05 {stats['q05']:.4g}, "
              f"q95 {stats['q95']:.4g}]  max {stats['max']:.4g}"
              f"{_unit(key)}")
    if args.out:
        print(f"results in {args.out}/ (runs.csv, summary.json"
              + "".join(f", {f}" for f in s.get("figures", [])) + ")")
    if s.get("kept_runs"):
        print("runs kept on their own: " + ", ".join(f"{args.out}/{d}/" for d in s["kept_runs"]))
    return 0


def _overrides(args) -> dict:
    from cvdrake.diagrams.config import load_toml, parse_assignment

    overrides: dict = {}
    if args.config:
        overrides.update(load_toml(args.config))
    for item in args.set:
        key, value = parse_assignment(item)
        overrides[key] = value
    return overrides


def _run(args) -> int:
    from cvdrake.diagrams.config import to_toml
    from cvdrake.diagrams.runner import resolved_config, run

    overrides = _overrides(args)
    if args.print_config:
        sys.stdout.write(to_toml(resolved_config(args.name, overrides, args.duration)))
        return 0
    result = run(args.name, overrides, seed=args.seed, duration=args.duration, out=args.out,
                 plots=not args.no_plots, progress=None, max_wall=args.max_wall)
    print(f"{result.scenario}: {result.sim_time_s:g} s simulated in {result.wall_time_s:.2f} s "
          f"(realtime factor {result.realtime_factor or 0.0:.1f}x; simulation alone "
          f"{result.simulation_realtime_factor or 0.0:.1f}x, {result.engine} engine), "
          f"seed {result.seed}")
    if result.engine_note:
        print(f"note: {result.engine_note}")
    width = max((len(k) for k in result.metrics), default=0)
    for key, value in result.metrics.items():
        note = result.notes.get(key)
        print(f"  {key:<{width}} = {value:.6g}{_unit(key)}"
              + (f" ({note})" if note else ""))
    if result.feasible is not None:
        print(f"  feasible: {'yes' if result.feasible else 'no'} ({result.feasibility})")
    for text in result.tables.values():
        print()
        print(text.rstrip("\n"))
    if args.out:
        print(f"results in {args.out}/ ({', '.join(result.files + ['summary.json'])})")
    if result.status == "unsettled":
        _say(f"warning: {result.scenario} unsettled: {_one_line(result.reason)}")
    return 0


def _unit(metric: str) -> str:
    """" <unit>" of a metric as the glossary gives it ("" where it has none or no unit)."""
    from cvdrake.diagrams.glossary import metric_doc

    try:
        unit = metric_doc(metric)[0]
    except KeyError:
        return ""
    return f" {unit}" if unit else ""


def _one_line(text: str) -> str:
    """The first non-empty line of `text`, control characters escaped, bounded in length."""
    from cvdrake.diagrams.config import brief

    lines = [line.strip() for line in str(text).splitlines() if line.strip()]
    return brief(lines[0] if lines else "", _MAX_LINE)


def _say(message: str):
    print(f"cvdrake: {message}", file=sys.stderr)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so it cleans up as for Ctrl-C."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def main(argv=None) -> int:
    """Run the command line `argv` (default `sys.argv[1:]`); returns the exit status."""
    debug = os.environ.get("CVDRAKE_DEBUG", "") not in ("", "0")
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None
    try:
        return _main(argv)
    except _Terminated:
        _say("terminated")
        return 143
    except KeyboardInterrupt:
        _say("interrupted")
        return 130
    except _UsageError as err:
        _say(f"error: {_one_line(err)}")
        return 2
    except Exception as err:
        from cvdrake.diagrams.config import ConfigError, brief
        from cvdrake.diagrams.results import ENVIRONMENT_ERRNOS
        from cvdrake.diagrams.simulation import SimulationError

        if isinstance(err, SimulationError):
            name = err.result.scenario if err.result is not None else "run"
            _say(f"{name} {_one_line(err)}")
            return 1
        if isinstance(err, OSError) and err.errno in ENVIRONMENT_ERRNOS and not debug:
            where = f" ({brief(str(err.filename), 160)})" if err.filename else ""
            _say(f"{os.strerror(err.errno).lower()}{where}: the results are incomplete")
            return 1
        if isinstance(err, ConfigError) or (isinstance(err, (ValueError, OSError)) and not debug):
            _say(f"error: {_one_line(err) or type(err).__name__}")
            return 2
        if debug:
            raise
        _say(f"internal error: {type(err).__name__}: {_one_line(err)} (rerun with "
             "CVDRAKE_DEBUG=1 for the traceback)")
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv) -> int:
    args = _parser().parse_args(argv)
    if args.command == "list":
        from cvdrake.diagrams.scenarios import get_scenario, scenario_names

        names = scenario_names()
        width = max(len(n) for n in names)
        for name in names:
            print(f"{name:<{width}}  {get_scenario(name).summary}")
        return 0
    if args.command == "replay":
        return _replay(args)
    remove = _announce_compiling()
    try:
        if args.command == "analyze":
            return _analyze(args)
        if args.command == "campaign":
            return _campaign(args)
        return _run(args)
    finally:
        remove()


COMPILING = ("compiling kernels for a configuration met for the first time (once: 15-45 s "
             "per scenario family; later runs load them)")


def _announce_compiling():
    """Say `COMPILING` once, on stderr, when this process first compiles a kernel; returns
    the function that stops listening."""
    from cvdrake.kernels import on_compile

    said = []

    def say(module_name):
        if not said:
            said.append(module_name)
            _say(COMPILING)

    return on_compile(say)


if __name__ == "__main__":
    sys.exit(main())
