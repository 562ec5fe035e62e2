import numpy as np
import pytest
from pydrake.symbolic import MakeVectorVariable, Variable

from cvdrake.actuators import QuadrotorActuators
from cvdrake.params import KGF_IN_N, QuadrotorParams
from cvdrake.diagrams.simulation import make_simulator

Q = QuadrotorParams()


# checks: (2.9)
def test_pwm_map_2_9_and_its_inverse():
    for pwm in np.linspace(1.0, 200.0, 50):
        f = Q.rotor_force(pwm)
        assert f == pytest.approx(KGF_IN_N * (0.053 + 3.0153e-5 * pwm ** 2))
        assert Q.pwm_for_force(f) == pytest.approx(pwm, rel=1e-12)
    assert Q.max_rotor_force() == pytest.approx(KGF_IN_N * (0.053 + 3.0153e-5 * 160 ** 2))
    assert Q.pwm_for_force(0.0) < 1e-5  # below the pwm-0 force: pwm 0


def test_reversible_rotors_run_both_ways_through_zero_with_the_same_cap():
    R = QuadrotorParams(reversible=True)
    assert R.pwm_floor == -R.pwm_cap and Q.pwm_floor == 0.0
    assert R.max_rotor_force() == pytest.approx(Q.max_rotor_force(), rel=1e-14)
    assert R.min_rotor_force() == -R.max_rotor_force()
    assert R.rotor_force(0.0) == 0.0
    for force in np.linspace(-8.0, 8.0, 33):
        assert R.rotor_force(R.pwm_for_force(force)) == pytest.approx(force, abs=1e-12)
        assert R.pwm_for_force(-force) == -R.pwm_for_force(force)
    x = Variable("x")  # the symbolic forms (the compiled cores) agree with the floats
    for value in (-5.0, -1e-3, 0.0, 2.0):
        env = {x: value}
        assert R.pwm_for_force(x).Evaluate(env) == pytest.approx(R.pwm_for_force(value))
        assert R.rotor_force(x).Evaluate(env) == pytest.approx(R.rotor_force(value))
    act = QuadrotorActuators(QuadrotorParams(reversible=True, motor_time_constant=0.0))
    ctx = act.CreateDefaultContext()
    act.get_input_port(0).FixValue(ctx, [-0.3, -20.0, 0.0, 3.0])
    forces = act.GetOutputPort("rotor_forces").Eval(ctx)
    assert forces == pytest.approx([-0.3, -R.max_rotor_force(), 0.0, 3.0], abs=1e-12)
    with pytest.raises(ValueError, match="reversible"):
        QuadrotorParams(reversible="yes")


def _actuators_at(command, *, tau=None, **kw):
    params = Q if tau is None else QuadrotorParams(motor_time_constant=tau)
    act = QuadrotorActuators(params, **kw)
    ctx = act.CreateDefaultContext()
    act.get_input_port(0).FixValue(ctx, command)
    return act, ctx


def test_saturation_holds_pwm_in_0_to_cap_and_forces_in_the_implied_range():
    act, ctx = _actuators_at([20.0, -3.0, 4.0, Q.hover_rotor_force()], tau=0.0)
    pwm = act.GetOutputPort("pwm").Eval(ctx)
    assert pwm[0] == Q.pwm_cap and pwm[1] == pytest.approx(0.0, abs=1e-5)
    forces = act.GetOutputPort("rotor_forces").Eval(ctx)
    assert forces[0] == pytest.approx(Q.max_rotor_force())
    assert forces[1] == pytest.approx(Q.min_rotor_force(), abs=1e-9)
    assert forces[2] == pytest.approx(4.0) and forces[3] == pytest.approx(Q.hover_rotor_force())


def test_first_order_motor_step_response_is_exponential():
    tau = 0.05
    act = QuadrotorActuators(QuadrotorParams(motor_time_constant=tau))
    sim = make_simulator(act)
    ctx = sim.get_mutable_context()
    f_target = 6.0
    act.get_input_port(0).FixValue(ctx, np.full(4, f_target))
    w0 = 200.0
    ctx.SetContinuousState(np.full(4, w0))
    w_target = Q.pwm_for_force(f_target) * Q.motor_speed_per_pwm
    for t in [0.01, 0.05, 0.2]:
        sim.AdvanceTo(t)
        w = act.GetOutputPort("motor_speeds").Eval(ctx)
        assert np.allclose(w, w_target + (w0 - w_target) * np.exp(-t / tau), atol=1e-7)
    f = act.GetOutputPort("rotor_forces").Eval(ctx)
    assert np.allclose(f, Q.rotor_force(w / Q.motor_speed_per_pwm))


def test_rotor_failure_event_drops_that_force_to_zero_at_its_time():
    act = QuadrotorActuators(Q, failed_rotor=3, failure_time=0.5)
    sim = make_simulator(act)
    ctx = sim.get_mutable_context()
    act.get_input_port(0).FixValue(ctx, np.full(4, Q.hover_rotor_force()))
    ctx.SetContinuousState(np.full(4, act.hover_speed()))
    sim.AdvanceTo(0.49)
    assert np.allclose(act.GetOutputPort("rotor_forces").Eval(ctx), Q.hover_rotor_force())
    sim.AdvanceTo(0.6)
    f = act.GetOutputPort("rotor_forces").Eval(ctx)
    assert f[2] == 0.0 and np.allclose(f[[0, 1, 3]], Q.hover_rotor_force())
    # the command still goes out (what a detector compares the speed against)
    assert act.GetOutputPort("pwm").Eval(ctx)[2] == pytest.approx(Q.hover_pwm())
    speeds = act.GetOutputPort("motor_speeds").Eval(ctx)
    expected = act.hover_speed() * np.exp(-0.1 / Q.motor_time_constant)
    assert speeds[2] == pytest.approx(expected, rel=1e-5)


def test_bad_actuator_options_are_refused():
    with pytest.raises(ValueError, match="failed_rotor must be 1..4"):
        QuadrotorActuators(Q, failed_rotor=0)
    with pytest.raises(ValueError, match="failure_time"):
        QuadrotorActuators(Q, failed_rotor=1, failure_time=-1.0)


def test_actuators_convert_to_autodiff_and_symbolic():
    act = QuadrotorActuators(Q, failed_rotor=2, failure_time=1.0)
    ad = act.ToAutoDiffXd()
    ad.CreateDefaultContext()
    sym = act.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    ctx.SetTime(Variable("t"))
    ctx.SetContinuousState(MakeVectorVariable(4, "w"))
    sym.get_input_port(0).FixValue(ctx, MakeVectorVariable(4, "f"))
    assert len(sym.EvalTimeDerivatives(ctx).CopyToVector()) == 4
    assert len(sym.GetOutputPort("rotor_forces").Eval(ctx)) == 4


@pytest.mark.parametrize("reversible", [False, True])
def test_the_actuators_and_thrust_sensor_take_their_numbers_from_the_context(reversible):
    """The pwm map, cap, motor speed per pwm and time constant are a numeric parameter: set
    in the Context, the outputs and motor rates are those of actuators built on them."""
    import dataclasses

    from cvdrake.sensors import ThrustFromMotorSpeeds

    base = QuadrotorParams(reversible=reversible)
    other = dataclasses.replace(base, pwm_offset_kgf=0.06, pwm_gain_kgf=3.3e-5,
                                pwm_cap=150.0, motor_time_constant=0.03,
                                motor_speed_per_pwm=4.6)
    command, speeds = [3.0, 9.5, 4.2, 0.1], [400.0, 410.0, 380.0, 395.0]
    results = []
    for system, numbers in ((QuadrotorActuators(other), None),
                            (QuadrotorActuators(base), other.numbers())):
        ctx = _context_with(system, numbers)
        ctx.SetContinuousState(speeds)
        system.get_input_port(0).FixValue(ctx, command)
        rates = system.EvalTimeDerivatives(ctx).CopyToVector()
        results.append([system.GetOutputPort(n).Eval(ctx) for n in
                        ("pwm", "motor_speeds", "rotor_forces")] + [rates])
    for got, expected in zip(results[1], results[0]):
        assert np.allclose(got, expected, rtol=1e-13, atol=1e-12)
    assert results[0][0].max() == 150.0  # the cap of the numbers set
    thrusts = []
    for sensor, numbers in ((ThrustFromMotorSpeeds(other), None),
                            (ThrustFromMotorSpeeds(base), other.numbers())):
        ctx = _context_with(sensor, numbers)
        sensor.get_input_port(0).FixValue(ctx, speeds)
        thrusts.append(sensor.get_output_port(0).Eval(ctx)[0])
    assert thrusts[1] == pytest.approx(thrusts[0], rel=1e-14)


def _context_with(system, numbers):
    """A default Context of `system` with its vehicle numbers `numbers` (None: its own)."""
    ctx = system.CreateDefaultContext()
    if numbers is not None:
        ctx.get_mutable_numeric_parameter(system.numbers_index).SetFromVector(numbers)
    return ctx
