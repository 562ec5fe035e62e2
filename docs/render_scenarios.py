"""Render the committed pictures of the scenario pages: every registered scenario run with
its defaults (seed 0), its headline figure copied to docs/scenarios/NAME.png, a still of its
3-D replay at 70 % of the flight (headless Chromium, where installed), its overview and its
block diagram to docs/scenarios/NAME.replay.png, NAME.overview.png and NAME.diagram.svg,
and what the run gave (status, metrics, engine, the command) to docs/scenarios/NAME.json.

    python docs/render_scenarios.py [NAME ...]

The docs build does not run scenarios; it reads these files (each page says so and names
the command). A scenario without its rendering, or whose rendering was made with other
defaults than the scenario has now (the record keeps the resolved config), fails
tests/test_docs.py.
"""

import json
import os
import shutil
import sys
import tempfile

from cvdrake import diagrams
from cvdrake.diagrams.browser import capture_replay, find_chromium
from cvdrake.diagrams.replay import write_replay
from cvdrake.diagrams.runner import run_scene
from cvdrake.diagrams.scenarios import registered
from cvdrake.diagrams.simulation import SimulationError

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "scenarios")


def headline(name, files, planar):
    """The figure a page shows: the one named after the scenario, else path3d.png where
    there is one (not for the car, whose plane its own path figure shows), else the
    first figure."""
    pngs = [f for f in files if f.endswith(".png") and not f.startswith("diagram")]
    if name.replace("-", "_") + ".png" in pngs:
        return name.replace("-", "_") + ".png"
    if "path3d.png" in pngs and not planar:
        return "path3d.png"
    pngs = [f for f in pngs if f != "path3d.png"]
    return pngs[0] if pngs else None


def more_figures(files, figure):
    """The further figures a page shows after its headline: the run's overview where it
    draws one, then its logical block diagram (the SVG Graphviz lays out, else the PNG)."""
    diagram = "diagram.svg" if "diagram.svg" in files else "diagram.png"
    return [f for f in ("overview.png", diagram) if f in files and f != figure]


def render_overrides(name):
    """What a rendering sets: no replay (the pages show figures), for a scenario that has one."""
    return {"replay": False} if "replay" in registered()[name].defaults else {}


def render(name):
    with tempfile.TemporaryDirectory() as out:
        try:
            result = diagrams.run(name, render_overrides(name), out=out)
        except SimulationError as err:
            result = err.result
        scene = run_scene(name, result.config, result.series)
        figure = headline(name, result.files, scene is not None and scene.planar)
        if figure:
            shutil.copyfile(os.path.join(out, figure), os.path.join(HERE, f"{name}.png"))
        more = more_figures(result.files, figure)
        for extra in more:
            stem, ext = os.path.splitext(extra)
            shutil.copyfile(os.path.join(out, extra), os.path.join(HERE, f"{name}.{stem}{ext}"))
        if scene is not None and find_chromium() is not None and result.sim_time_s > 0:
            # a still of the 3-D replay, at 70 % of the flight
            write_replay(scene, os.path.join(out, "replay.html"))
            capture_replay(os.path.join(out, "replay.html"),
                           os.path.join(HERE, f"{name}.replay.png"),
                           at=round(0.7 * result.sim_time_s, 1))
            more.insert(0, "replay.png")
        record = {"scenario": name, "command": f"cvdrake run {name} --out DIR",
                  "status": result.status, "reason": result.reason,
                  "figure": figure, "more_figures": more, "engine": result.engine,
                  "sim_time_s": result.sim_time_s, "wall_time_s": round(result.wall_time_s, 1),
                  "metrics": result.metrics, "files": result.files,
                  "config": result.config}
        with open(os.path.join(HERE, f"{name}.json"), "w") as fh:
            json.dump(record, fh, indent=1)
            fh.write("\n")
        print(f"{name}: {result.status}, {figure}, {result.wall_time_s:.1f} s", flush=True)


if __name__ == "__main__":
    os.makedirs(HERE, exist_ok=True)
    for scenario in sys.argv[1:] or diagrams.scenario_names():
        render(scenario)
