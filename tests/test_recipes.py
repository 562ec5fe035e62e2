"""The recipes of docs/recipes (the how-to page shows them): a vehicle, an attitude law, a
scenario, an analysis and a campaign, each one file that works where the recipe says to
put it. Each is loaded here as the registries would load it, used, and removed."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.scenarios import get_scenario

RECIPES = Path(__file__).resolve().parents[1] / "docs" / "recipes"


def _load(name):
    """Import the recipe `name` as a module (what a registry's discovery does)."""
    spec = importlib.util.spec_from_file_location(f"recipe_{name}", RECIPES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_recipes_are_the_five_additions():
    assert sorted(p.name for p in RECIPES.iterdir()) == [
        "analysis.py", "campaign.toml", "law.py", "scenario.py", "vehicle.py"]


def test_a_vehicle_is_one_file():
    from cvdrake.diagrams.vehicles import make_vehicle
    from cvdrake.vehicles import unregister_vehicle, vehicle_names

    _load("vehicle")
    try:
        assert "four-thrusters" in vehicle_names()
        block = make_vehicle("four-thrusters")
        assert block.model.input_names == ("a", "b", "c", "d")
        # a choice of every vehicle key at once, its body the table's default
        config = get_scenario("attitude-stabilization").resolve({"vehicle": "four-thrusters"})
        assert config["vehicle"] == "four-thrusters"
    finally:
        unregister_vehicle("four-thrusters")
    with pytest.raises(ConfigError, match="'four-thrusters' is not one of"):
        get_scenario("attitude-stabilization").resolve({"vehicle": "four-thrusters"})


def test_a_law_is_one_file():
    from cvdrake.analysis.lyapunov import check_attitude_candidate
    from cvdrake.controllers import attitude_law, unregister_law

    _load("law")
    try:
        law = attitude_law("6.19-damped", J=np.eye(3), factor=3.0)
        assert np.allclose(law.K2, 18.0 * np.eye(3))
        config = get_scenario("cascade-tracking-circle").resolve(
            {"attitude.law": "6.19-damped", "attitude.factor": 1.5})
        assert config["attitude"] == {"law": "6.19-damped", "K1": 100.0, "K2": 20.0,
                                      "factor": 1.5}
        report = check_attitude_candidate("6.19-damped", samples=200)
        assert report.violations.size == 0
    finally:
        unregister_law("6.19-damped")


def test_a_scenario_is_one_file():
    from cvdrake.diagrams.scenario import unregister

    _load("scenario")
    try:
        result = diagrams.run("attitude-step", {"step_deg": 60.0}, progress=False)
        assert result.status == "ok" and result.engine == "fast"
        assert result.metrics["initial_attitude_error"] == pytest.approx(
            np.sqrt(8.0) * np.sin(np.radians(30.0)), rel=1e-6)  # ||I - R||_F at 60 deg
        assert result.metrics["final_attitude_error"] < 1e-3
        with pytest.raises(ConfigError, match="'step_deg': 200.0 is outside its range"):
            get_scenario("attitude-step").resolve({"step_deg": 200.0})
        with pytest.raises(ConfigError, match="starts from step_deg"):
            get_scenario("attitude-step").resolve({"initial.rotvec": [0.1, 0.0, 0.0]})
    finally:
        unregister("attitude-step")


def test_an_analysis_is_one_file(tmp_path):
    from cvdrake.analysis.catalogue import run_analysis, unregister_analysis

    _load("analysis")
    try:
        result = run_analysis("designed-roots", out=tmp_path)
        assert max(result["largest_error"]) < 1e-6
        assert result["slowest_time_constant_s"] == pytest.approx(
            [1.0 / (3.0 - np.sqrt(5.0)), 1.0 / 3.0, 1.0 / 3.0], rel=1e-9)  # s^2 + 6 s + K1
        assert (tmp_path / "designed_roots.png").stat().st_size > 5000
    finally:
        unregister_analysis("designed-roots")


@pytest.mark.slow
def test_a_campaign_is_one_file(tmp_path):
    from cvdrake.analysis.campaign import run_campaign
    from cvdrake.analysis.campaigns import load_campaign

    campaign = load_campaign(str(RECIPES / "campaign.toml"))
    assert campaign.name == "campaign" and campaign.size == 6
    result = run_campaign(campaign, out=str(tmp_path), workers=1, plots=False)
    assert [row["status"] for row in result.rows] == ["ok"] * 6
    assert (tmp_path / "runs.csv").exists() and result.summary["runs"] == 6
