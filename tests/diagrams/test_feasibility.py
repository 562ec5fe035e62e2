"""Whether a run's actuators can do what its law asked (`cvdrake.diagrams.metrics`): the
peak demand of ideal actuators against the vehicle's limits, the share of samples that
saturating ones sat at a limit, and the line a run prints."""

import numpy as np

from cvdrake.diagrams.metrics import Feasibility, demand_feasibility, limit_feasibility


def test_a_demand_within_the_limits_is_feasible_and_says_its_range():
    demand = np.array([[1.0, 2.0], [3.0, -0.5]])
    assert demand_feasibility(demand, -1.0, 4.0, "rotor", "N") == Feasibility(
        True, "rotor demand -0.5 .. 3 N within -1 .. 4 N")


def test_a_demand_beyond_a_limit_names_the_peak_and_the_limit_it_passes():
    demand = np.array([[1.0, 355.0], [3.0, -0.5]])
    assert demand_feasibility(demand, -8.09, 8.09, "rotor", "N") == Feasibility(
        False, "rotor demand 355 N > cap 8.09 N")
    # below the floor by more than above the cap: the floor is named, per entry
    low = np.array([[1.0, -30.0], [9.0, 0.0]])
    assert demand_feasibility(low, [0.0, -8.0], [8.0, 8.0], "rotor", "N") == Feasibility(
        False, "rotor demand -30 N < floor -8 N")


def test_saturating_actuators_are_feasible_with_their_share_at_a_limit():
    assert limit_feasibility(0.0, "rotors") == Feasibility(True, "rotors never at a limit")
    assert limit_feasibility(0.0312, "rotors") == Feasibility(
        True, "rotors at a limit in 3.12 % of samples")
