"""Render the committed pictures of the analysis pages: every registered analysis run once,
its first figure copied to docs/analyses/NAME.png, any further one to
docs/analyses/NAME.STEM.png, and its headline numbers (with the command and the wall time)
to docs/analyses/NAME.json.

    python docs/render_analyses.py [NAME ...]

The docs build does not run analyses; it reads these files (each page says so).
"""

import json
import os
import shutil
import sys
import tempfile

from cvdrake.analysis.catalogue import analysis_names, headline_rows, run_analysis

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "analyses")


def render(name):
    with tempfile.TemporaryDirectory() as out:
        result = run_analysis(name, out=out)
        pngs = [f for f in result["files"] if f.endswith(".png")]
        figure = pngs[0] if pngs else None
        for i, png in enumerate(pngs):
            target = f"{name}.png" if i == 0 else f"{name}.{os.path.splitext(png)[0]}.png"
            shutil.copyfile(os.path.join(out, png), os.path.join(HERE, target))
        record = {"analysis": name, "command": f"cvdrake analyze {name} --out DIR",
                  "figure": figure, "more_figures": pngs[1:],
                  "files": result["files"] + ["result.json"],
                  "wall_time_s": round(result["wall_time_s"], 1),
                  "headline": headline_rows(result)}
        with open(os.path.join(HERE, f"{name}.json"), "w") as fh:
            json.dump(record, fh, indent=1)
            fh.write("\n")
        print(f"{name}: {figure}, {result['wall_time_s']:.1f} s", flush=True)


if __name__ == "__main__":
    os.makedirs(HERE, exist_ok=True)
    for analysis in sys.argv[1:] or analysis_names():
        render(analysis)
