"""The run's picture is its logical block diagram: the blocks a control engineer draws and
the signals between them, the same on both engines, laid out by Graphviz where it is
installed and drawn by matplotlib where it is not."""

import shutil

import pytest

from cvdrake.diagrams.cascade import build_cascade
from cvdrake.diagrams.picture import logical_dot, logical_graph, write_diagram_pictures
from cvdrake.diagrams.runner import resolved_config


def _built(engine, **overrides):
    config = resolved_config("demo", {"engine": engine, **overrides}, duration=1.0)
    return build_cascade(config)


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["none", "mekf"])
def test_the_demo_s_logical_diagram_is_the_same_on_both_engines(estimator):
    reference, fast = _built("reference", estimator=estimator), _built("fast",
                                                                       estimator=estimator)
    assert (reference.engine, fast.engine) == ("reference", "fast")
    nodes, edges, groups = logical_graph(reference.diagram)
    assert logical_graph(fast.diagram) == (nodes, edges, groups)
    assert logical_dot(fast.diagram, "demo") == logical_dot(reference.diagram, "demo")
    wires = {(a, b) for a, b, _ in edges}
    # the cascade as drawn: trajectory -> outer loop -> attitude law -> actuators -> body
    assert {("trajectory", "position_controller"),
            ("position_controller", "attitude_controller"),
            ("attitude_controller", "stage 1"), ("stage 5", "rigid_body"),
            ("rigid_body", "imu"), ("rigid_body", "ips"), ("ips", "position_controller"),
            ("imu noise", "imu"), ("ips noise", "ips")} <= wires
    assert "mixer" in nodes["stage 1"] and "motors" in nodes["stage 3"]
    assert groups["rigid_body"] == "vehicle quadrotor" and "trajectory" not in groups
    assert not any("log" in node for node in nodes)  # loggers left out
    assert not any(kind in label for label in nodes.values()
                   for kind in ("ZeroOrderHold", "Multiplexer", "VectorLogSink"))
    if estimator == "mekf":
        assert {("imu", "attitude_filter"), ("attitude_filter", "attitude_controller")} \
            <= wires and ("imu", "attitude_controller") not in wires
    else:
        assert ("imu", "attitude_controller") in wires and "attitude_filter" not in nodes


@pytest.mark.slow
def test_the_pictures_are_laid_out_by_graphviz_or_drawn_without_it(tmp_path, monkeypatch):
    diagram = _built("fast").diagram
    (tmp_path / "dot").mkdir()
    (tmp_path / "plain").mkdir()
    if shutil.which("dot"):
        written = write_diagram_pictures(diagram, str(tmp_path / "dot" / "diagram"), "demo")
        assert [p.rsplit("/", 1)[1] for p in written] == [
            "diagram.dot", "diagram.drake.dot", "diagram.svg", "diagram.png"]
        svg = (tmp_path / "dot" / "diagram.svg").read_text()
        assert "attitude controller" in svg and "rigid body" in svg
    monkeypatch.setattr(shutil, "which", lambda name: None)
    written = write_diagram_pictures(diagram, str(tmp_path / "plain" / "diagram"), "demo")
    assert [p.rsplit("/", 1)[1] for p in written] == ["diagram.dot", "diagram.drake.dot",
                                                      "diagram.png"]
    assert (tmp_path / "plain" / "diagram.png").read_bytes()[:4] == b"\x89PNG"
    assert '"trajectory" -> "position_controller"' in (tmp_path / "plain" /
                                                       "diagram.dot").read_text()


@pytest.mark.slow
@pytest.mark.parametrize("name, blocks", [
    ("car-circle", {("path_following", "car"), ("car", "ips_marker"),
                    ("ips_noisy", "ekf"), ("ekf", "path_following")}),
    ("cv-vs-cascade-noise", {("path_following", "thrust_integrators"),
                             ("thrust_integrators", "stage 1"), ("imu", "path_following"),
                             ("ips", "path_following"), ("imu noise", "imu")}),
    ("attitude-stabilization", {("reference", "attitude_controller"),
                                ("attitude_controller", "stage 1"), ("thrust", "stage 1")}),
])
def test_the_car_c_v_and_attitude_loops_draw_the_same_blocks_on_both_engines(name, blocks):
    from cvdrake.diagrams.scenarios import get_scenario

    graphs = {}
    for engine in ("reference", "fast"):
        output = get_scenario(name).simulate(resolved_config(name, {"engine": engine},
                                                             duration=0.5))
        assert output.engine == engine
        graphs[engine] = logical_graph(output.diagram)
    assert graphs["fast"] == graphs["reference"]
    assert blocks <= {(a, b) for a, b, _ in graphs["fast"][1]}
