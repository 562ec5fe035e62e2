"""The rotor-failure detector and the switch to the chapter-5 law, on their own."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Sine, ZeroOrderHold

from cvdrake.actuators import QuadrotorActuators
from cvdrake.controllers.fault_tolerant import FaultTolerantSwitch, ft_input_map
from cvdrake.fault_detection import RotorFailureDetector
from cvdrake.params import QuadrotorParams
from cvdrake.sensors import MOTOR_SPEED_PERIOD

Q = QuadrotorParams(reversible=True, motor_time_constant=0.005)


def _detector_rig(command, failure_time, **options):
    """Motors fed `command` [N] plus a 0.5 N sinusoid at 20 rad/s, held every millisecond
    like a flight computer's, rotor 2 failing at `failure_time`, their speeds sampled at
    1 kHz (the sample starting at 0) into a detector: (simulator, detector, its context)."""
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(command, float)))
    wave = builder.AddSystem(Sine(np.full(4, 0.5), np.full(4, 20.0), np.arange(4.0)))
    total = builder.AddSystem(Adder(2, 4))
    hold = builder.AddSystem(ZeroOrderHold(MOTOR_SPEED_PERIOD, 4))
    motors = builder.AddSystem(QuadrotorActuators(Q, failed_rotor=2,
                                                  failure_time=failure_time))
    sample = builder.AddSystem(ZeroOrderHold(MOTOR_SPEED_PERIOD, 4))
    detector = builder.AddSystem(RotorFailureDetector(Q, **options))
    builder.Connect(source.get_output_port(), total.get_input_port(0))
    builder.Connect(wave.get_output_port(0), total.get_input_port(1))
    builder.Connect(total.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), motors.get_input_port(0))
    builder.Connect(motors.GetOutputPort("motor_speeds"), sample.get_input_port())
    builder.Connect(motors.GetOutputPort("pwm"), detector.GetInputPort("pwm"))
    builder.Connect(sample.get_output_port(), detector.GetInputPort("motor_speeds"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    speeds = [motors.speed_for_force(f) for f in command]
    motors.GetMyMutableContextFromRoot(context).SetContinuousState(speeds)
    hold.GetMyMutableContextFromRoot(context).SetDiscreteState(command)
    return simulator, detector, detector.GetMyContextFromRoot(context)


def test_healthy_motors_leave_no_residual_and_a_stopped_one_is_declared_three_samples_on():
    command = [3.0, 2.5, 3.5, 2.0]
    simulator, detector, ctx = _detector_rig(command, failure_time=0.2)
    # the command changes every sample: a model one sample off would leave ~8 rad/s
    for t in np.arange(0.0105, 0.2, 0.0113):
        simulator.AdvanceTo(t)
        assert np.abs(detector.GetOutputPort("residuals").Eval(ctx)).max() <= 1e-4
    assert detector.GetOutputPort("residual_peak").Eval(ctx)[0] <= 1e-4
    assert detector.GetOutputPort("failed_rotor").Eval(ctx)[0] == 0.0
    simulator.AdvanceTo(0.25)
    # the sample at 0.201 s sees the first decay (18 % of the speed in 1 ms), the next one
    # makes two in a row: declared at 0.203 s
    assert detector.GetOutputPort("failed_rotor").Eval(ctx)[0] == 2.0
    assert detector.GetOutputPort("declared_at").Eval(ctx)[0] == pytest.approx(0.203)


def test_a_latency_delays_the_report_and_the_first_failure_stays_reported():
    simulator, detector, ctx = _detector_rig([3.0] * 4, failure_time=0.1, latency=0.02)
    simulator.AdvanceTo(0.1225)
    assert detector.GetOutputPort("failed_rotor").Eval(ctx)[0] == 0.0
    simulator.AdvanceTo(0.1235)
    assert detector.GetOutputPort("failed_rotor").Eval(ctx)[0] == 2.0
    simulator.AdvanceTo(0.3)
    assert detector.GetOutputPort("failed_rotor").Eval(ctx)[0] == 2.0
    assert detector.GetOutputPort("declared_at").Eval(ctx)[0] == pytest.approx(0.103)


@pytest.mark.parametrize("options, fragment", [
    ({"threshold": 0.0}, "threshold must be > 0"), ({"persistence": 1.5}, "persistence"),
    ({"latency": -1.0}, "latency must be >= 0"), ({"period": float("nan")}, "period")])
def test_bad_detector_options_are_refused_by_name(options, fragment):
    with pytest.raises(ValueError, match=fragment):
        RotorFailureDetector(Q, **options)
    with pytest.raises(ValueError, match="motor_time_constant must be > 0"):
        RotorFailureDetector(QuadrotorParams(motor_time_constant=0.0))


def _switch_rig(report, w, nominal=(11.0, 0.1, -0.2, 0.05)):
    builder = DiagramBuilder()
    switch = builder.AddSystem(FaultTolerantSwitch(ft_input_map(Q)))
    for port, value in (("nominal", nominal), ("fault_tolerant", w),
                        ("failed_rotor", [report])):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(source.get_output_port(), switch.GetInputPort(port))
    simulator = Simulator(builder.Build())
    return simulator, switch, switch.GetMyContextFromRoot(simulator.get_context())


def test_before_a_report_the_nominal_command_passes_and_after_it_the_law_s_integrators_run():
    simulator, switch, ctx = _switch_rig(0.0, [2.0, 0.01, 0.2])
    simulator.AdvanceTo(0.05)
    assert list(switch.GetOutputPort("thrust_torque").Eval(ctx)) == [11.0, 0.1, -0.2, 0.05]
    assert switch.GetOutputPort("mode").Eval(ctx)[0] == 0.0
    assert switch.GetOutputPort("switched_at").Eval(ctx)[0] == -1.0
    u_d, tau_q, tau_r = 2.0, 0.01, 0.2
    simulator, switch, ctx = _switch_rig(2.0, [u_d, tau_q, tau_r])
    simulator.AdvanceTo(0.0505)  # switched at the first sample, 50 samples of u_d since
    assert switch.GetOutputPort("switched_at").Eval(ctx)[0] == 0.0
    zeta = switch.GetOutputPort("zeta").Eval(ctx)  # exact at any time for a held u_d
    assert zeta == pytest.approx([11.0 + 0.5 * u_d * 0.0505 ** 2, u_d * 0.0505], abs=1e-12)
    command = switch.GetOutputPort("thrust_torque").Eval(ctx)  # zeta1 of the last sample
    expected = ft_input_map(Q) @ [11.0 + 0.5 * u_d * 0.05 ** 2, tau_q, tau_r]
    assert command == pytest.approx(expected, abs=1e-12)


def test_a_report_of_a_rotor_the_law_was_not_derived_for_stops_with_one_line():
    simulator, _, _ = _switch_rig(3.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="rotor 3 reported failed at t = 0 s: the "
                       "fault-tolerant law is derived for rotor 2 only"):
        simulator.AdvanceTo(0.01)
