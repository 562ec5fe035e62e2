"""The seed study of `rotor-failure-in-flight` (`cvdrake analyze rotor-failure-seeds` runs
ten seeds; here one, and one whose detector is too late)."""

from cvdrake.analysis.fault_recovery import WORST_IS_LARGEST, distance_figure, seed_study


def test_a_seed_study_reports_each_run_and_the_worst_and_counts_a_run_that_failed():
    study = seed_study([4], duration=11.0)
    (run,) = study["runs"]
    assert run["seed"] == 4 and run["status"] == "ok" and study["all_ok"]
    assert set(WORST_IS_LARGEST) <= set(study["worst"])
    assert study["worst"]["max_deviation_after_failure"] == \
        run["metrics"]["max_deviation_after_failure"] <= 0.05
    t, d = study["distances"][4]
    assert d[t >= 5.0].max() == run["metrics"]["max_deviation_after_failure"]
    late = seed_study([0], {"detector.latency": 0.3}, duration=11.0)
    assert not late["all_ok"] and late["runs"][0]["status"] == "diverged"
    assert "exceeds its limit 0.5" in late["runs"][0]["reason"]
    assert distance_figure(late, "title").axes  # the figure draws the run that failed too
