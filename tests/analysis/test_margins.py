"""Loop margins (`cvdrake.analysis.margins`): the period map's input matrix against finite
differences, python-control state spaces, the attitude loop's phase margin against the
closed form of a double integrator under PD with its delays, and the margins against the
loops' own behaviour in the time domain."""

import warnings

import numpy as np
import pytest

control = pytest.importorskip("control")

from cvdrake.analysis.margins import (  # noqa: E402
    attitude_loop,
    delay_check,
    gain_check,
    loop_margins,
    outer_loop,
    spectral_radius,
)
from cvdrake.diagrams.baselines import controller_tables  # noqa: E402
from cvdrake.diagrams.vehicles import make_vehicle  # noqa: E402
from cvdrake.sensors import IMU_PERIOD  # noqa: E402

SATELLITE = {"attitude": {"law": "6.19", "K1": 100.0, "K2": 20.0}}


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_a_linearization_is_a_python_control_state_space_continuous_or_discrete():
    from cvdrake.analysis.attitude import attitude_eigenvalues
    from cvdrake.analysis.linearize import Linearization

    _, A = attitude_eigenvalues("6.19", K1=9.0, K2=6.0)
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    continuous = Linearization(A, B, np.eye(6), np.zeros((6, 3)), np.eye(6), [])
    sys = continuous.to_control()
    assert sys.isctime() and sys.nstates == 6
    np.testing.assert_allclose(np.sort_complex(sys.poles()), np.sort_complex(
        np.linalg.eigvals(A)), atol=1e-9)
    loop = attitude_loop(SATELLITE, vehicle="satellite")
    discrete = Linearization(loop.A, loop.B, np.eye(len(loop.A)), np.zeros((len(loop.A), 4)),
                             np.eye(len(loop.A)), [], period=IMU_PERIOD).to_control()
    assert discrete.isdtime() and discrete.dt == IMU_PERIOD


def test_the_held_input_s_matrix_is_the_flow_s_derivative():
    """`period_map`'s B (AutoDiffXd through the Drake simulation) against a central
    difference of the same simulation (the same integrator) in the input held over the
    period: the rigid body from a tumbling state under a held (u_t, tau)."""
    from pydrake.systems.analysis import Simulator

    from cvdrake.analysis.linearize import period_map
    from cvdrake.params import RigidBodyParams
    from cvdrake.plants import RigidBodyPlant, rigid_body_state
    from cvdrake.so3 import exp

    plant = RigidBodyPlant(RigidBodyParams())
    context = plant.CreateDefaultContext()
    x0 = rigid_body_state(R=exp([0.3, -0.2, 0.5]), Omega=np.array([0.4, -0.3, 0.8]))
    context.SetContinuousState(x0)
    u0 = np.array([40.0, 0.1, -0.2, 0.05])
    plant.get_input_port(0).FixValue(context, u0)
    lin = period_map(plant, context, 0.05, input_port=plant.get_input_port(0))

    def flow(u):
        ctx = plant.CreateDefaultContext()
        ctx.SetContinuousState(x0)
        plant.get_input_port(0).FixValue(ctx, u)
        sim = Simulator(plant, ctx)  # the same integrator as the period map's
        sim.AdvanceTo(0.05)
        return ctx.get_continuous_state_vector().CopyToVector()

    h = 1e-4
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        difference = (flow(u0 + e) - flow(u0 - e)) / (2 * h)
        np.testing.assert_allclose(lin.B[:, k], difference, rtol=1e-5, atol=1e-9)


def test_the_attitude_loop_s_phase_margin_is_the_pd_loop_s_with_its_delays():
    """On the satellite (torque applied as commanded) the loop is K2 s + K1 over s^2 with
    one sample of computation delay and the hold's half sample: the phase margin is
    atan(K2 w_c / K1) - 1.5 T w_c at |L(j w_c)| = 1, to 0.3 deg; a loop without a lower
    gain margin (type 2)."""
    loop = attitude_loop(SATELLITE, vehicle="satellite")
    margins = loop_margins(loop, 1)
    K1, K2, T = 100.0, 20.0, IMU_PERIOD
    w_c = np.sqrt((K2 ** 2 + np.sqrt(K2 ** 4 + 4 * K1 ** 2)) / 2)  # |K2 j w + K1| = w^2
    predicted = np.degrees(np.arctan(K2 * w_c / K1) - 1.5 * T * w_c)
    assert margins.gain_crossover == pytest.approx(w_c, rel=2e-3)
    assert margins.phase_margin == pytest.approx(predicted, abs=0.3)
    assert margins.delay_margin == pytest.approx(np.radians(margins.phase_margin) / w_c,
                                                 rel=3e-3)
    assert margins.lower_gain_margin == 0.0
    assert margins.delay_margin_periods > 50  # against the one sample the loop carries


def test_the_upper_gain_margin_is_where_the_loop_s_eigenvalues_leave_the_unit_disc():
    """python-control's gain margin (frequency domain) against the closed loop's spectral
    radius as the channel's gain varies: below 1 just under it, above 1 just over it."""
    loop = attitude_loop(controller_tables("thesis", make_vehicle("quadrotor").body))
    margins = loop_margins(loop, 2)
    assert spectral_radius(loop, 2, 0.995 * margins.gain_margin) < 1.0
    assert spectral_radius(loop, 2, 1.005 * margins.gain_margin) > 1.0


@pytest.mark.slow
def test_at_its_gain_margin_the_nonlinear_attitude_loop_oscillates_at_the_phase_crossover():
    """The quadrotor's attitude loop (motors, mixer, the thesis' inner gains): with the roll
    torque's gain at 0.9, 1 and 1.1 times its margin the nonlinear diagram decays, holds
    (|growth| < 0.05 /s) and grows; at the margin it oscillates at the phase crossover
    within 1 % (the acceptance asks 10 %); a delay of 0.9 (1.1) times the delay margin
    keeps (loses) the loop."""
    loop = attitude_loop(controller_tables("thesis", make_vehicle("quadrotor").body))
    margins = loop_margins(loop, 1)
    below, at, above = gain_check(loop, 1, margins)
    assert below["growth"] < -1.0 and above["growth"] > 1.0 and abs(at["growth"]) < 0.05
    assert at["frequency"] == pytest.approx(margins.phase_crossover, rel=0.01)
    stable, lost = delay_check(loop, 1, margins)
    assert stable["spectral_radius"] < 1.0 < lost["spectral_radius"]


@pytest.mark.slow
def test_the_outer_loop_s_margins_hold_in_the_time_domain_and_its_rate_terms_set_a_floor():
    """The hover cascade broken at its held command. Thesis controller: the roll command
    alone carries part of the loop (the rate terms Omega_d carry the rest), so the loop
    opened there is unstable and a gain below about 0.69 loses it: the lower margin is
    1/|L| at low frequency. LQR (no rate terms): no lower margin. The thrust channel's
    gain margin holds in the nonlinear diagram: it decays below it, grows above it, at the
    phase crossover (5 %)."""
    body = make_vehicle("quadrotor").body
    thesis = outer_loop(controller_tables("thesis", body))
    roll = loop_margins(thesis, 1)
    assert 0.6 < roll.lower_gain_margin < 0.8
    low = np.abs(thesis.frequency_response(1, [1e-3]))[0]
    assert roll.lower_gain_margin == pytest.approx(1.0 / low, rel=1e-3)
    assert spectral_radius(thesis, 1, 0.0) > 1.0
    lqr = outer_loop(controller_tables("lqr", body))
    assert loop_margins(lqr, 1).lower_gain_margin == 0.0
    thrust = loop_margins(thesis, 0)
    below, at, above = gain_check(thesis, 0, thrust, duration=0.6)
    assert below["growth"] < 0 < above["growth"]
    assert at["frequency"] == pytest.approx(thrust.phase_crossover, rel=0.05)
