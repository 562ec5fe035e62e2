"""The attitude-law contract (`cvdrake.controllers.laws.AttitudeController`): every
registered law has its ports, its parameter table and an exact dV/dt, so that each flies in
every attitude and cascade scenario by `--set attitude.law=` alone; F_{R,Omega} is one of
them."""

import numpy as np
import pytest

from cvdrake import diagrams
from cvdrake.controllers import AttitudeController, attitude_law, law_names, law_spec
from cvdrake.diagrams.config import ConfigError
from cvdrake.diagrams.scenarios import get_scenario
from cvdrake.so3 import exp

_INPUTS = ["R", "Omega", "reference"]
_OUTPUTS = ["torque", "lyapunov", "attitude_error", "f", "f_dot"]
J = np.diag([0.2, 0.25, 0.3])


def _ports(system, count, get):
    return [get(i).get_name() for i in range(count)]


@pytest.mark.parametrize("name", sorted(law_names()))
def test_every_registered_law_keeps_the_contract(name):
    spec = law_spec(name)
    law = attitude_law(name, J=J)
    assert isinstance(law, AttitudeController)
    assert _ports(law, law.num_input_ports(), law.get_input_port) == _INPUTS
    outputs = _ports(law, law.num_output_ports(), law.get_output_port)
    assert outputs[:5] == _OUTPUTS
    assert outputs[5:] == [n for n, _ in law.EXTRA_OUTPUTS]
    assert set(law.NUMBERS) >= {"J"} and all(hasattr(law, n) for n in law.NUMBERS)
    # each parameter has its default, and the defaults build the law
    assert spec.defaults() == {k: e.default for k, e in spec.parameters.items()}
    with pytest.raises(ValueError, match=f"attitude law '{name}' takes no parameter bogus"):
        attitude_law(name, J=J, bogus=1.0)
    # torque, V and f on the ports agree with the plain-function forms
    R, W = exp([0.4, -0.3, 0.2]), np.array([0.3, -0.2, 0.1])
    context = law.CreateDefaultContext()
    law.get_input_port(0).FixValue(context, R.reshape(9))
    law.get_input_port(1).FixValue(context, W)
    law.get_input_port(2).FixValue(context, np.concatenate([np.eye(3).reshape(9),
                                                            np.zeros(6)]))
    torque = law.GetOutputPort("torque").Eval(context)
    assert np.allclose(torque, law.torque(R, W, np.eye(3)), atol=1e-12)
    V, V_dot = law.lyapunov_rate(R, W, np.eye(3), np.zeros(3), np.zeros(3))
    assert law.GetOutputPort("lyapunov").Eval(context)[0] == pytest.approx(V, rel=1e-12)
    assert V_dot < 0  # away from the equilibrium, inside every law's domain
    f = law.GetOutputPort("f").Eval(context)
    assert np.allclose(f, law.error_vector(R, np.eye(3), W, np.zeros(3)), atol=1e-12)
    assert abs(np.linalg.det(law.input_matrix(R, np.eye(3)))) > 1e-3
    law.check_start(R, np.eye(3), W, np.zeros(3))


def test_the_f_r_omega_law_s_rate_and_lyapunov_rate_are_its_design():
    """g' on ``f_dot`` is A + B Omega' of the law's own acceleration; dV/dt of V = |g|^2/2
    from time jets of the loop (an independent route) is -g^T K g."""
    K = np.diag([4.0, 5.0, 6.0])
    law = attitude_law("fro", J=J, function="3", K=K)
    rng = np.random.default_rng(3)
    for _ in range(20):
        R, R_d = exp(rng.normal(size=3)), exp(rng.normal(size=3) * 0.5)
        W, W_d, u_d = rng.normal(size=3), rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.1
        _, V, g, g_dot, _ = law.law(R, W, R_d, W_d, u_d)
        assert np.allclose(g_dot, -K @ g, atol=1e-10)
        V_check, V_dot = law.lyapunov_rate(R, W, R_d, W_d, u_d)
        assert V_check == pytest.approx(0.5 * g @ g, rel=1e-12)
        assert V_dot == pytest.approx(-g @ K @ g, rel=1e-9, abs=1e-12)


def test_the_sampled_lyapunov_check_takes_every_registered_law():
    from cvdrake.analysis.lyapunov import candidates, check_attitude_candidate

    assert set(law_names()) <= set(candidates())
    report = check_attitude_candidate("fro", samples=300, K=3.0)
    assert report.violations.size == 0 and report.max_v_dot < 0


def test_the_attitude_table_follows_the_law_chosen():
    s = get_scenario("attitude-stabilization")
    assert s.resolve({})["attitude"] == {"law": "6.19", "K1": 9.0, "K2": 6.0, "rate_hz": 1000.0}
    fro = s.resolve({"attitude.law": "fro", "attitude.K": 3.0})["attitude"]
    assert fro == {"law": "fro", "function": "2", "K": 3.0, "a": 1.0, "rate_hz": 1000.0}
    # the cascade keeps its own inner gains for a law that takes them
    exact = get_scenario("demo").resolve({"attitude.law": "exact"})["attitude"]
    assert exact == {"law": "exact", "K1": 100.0, "K2": 20.0, "error_function": "6.4.2"}
    with pytest.raises(ConfigError) as err:
        s.resolve({"attitude.K": 3.0})
    assert str(err.value) == ("config key 'attitude.K' is a parameter of the law 'fro', not "
                              "of '6.19' (set attitude.law)")
    with pytest.raises(ConfigError, match="'attitude.K': eigenvalues .* outside its range"):
        s.resolve({"attitude.law": "fro", "attitude.K": -1.0})
    with pytest.raises(ConfigError, match="'attitude.function': '7' is not one of"):
        s.resolve({"attitude.law": "fro", "attitude.function": "7"})


@pytest.mark.parametrize("engine", ["fast", "reference"])
@pytest.mark.slow
def test_the_f_r_omega_law_flies_a_chapter_6_start_and_the_cascade_by_one_key(engine):
    upright = diagrams.run("attitude-stabilization", {
        "attitude.law": "fro", "engine": engine}, duration=10.0, progress=False)
    assert upright.engine == engine
    assert upright.metrics["initial_attitude_error"] > 2.8
    assert upright.metrics["final_attitude_error"] < 1e-3
    # an inner loop for the cascade: example 4 with a = 10 (on g = 0 the attitude error
    # decays at a rate set by a; example 2's decays at 1/s whatever K: the cascade diverges)
    cascade = diagrams.run("cascade-tracking-circle", {
        "attitude.law": "fro", "attitude.function": "4", "attitude.a": 10.0,
        "attitude.K": 20.0, "noise.profile": "none", "engine": engine}, duration=6.0,
        progress=False)
    assert cascade.engine == engine
    assert cascade.metrics["position_rms_error"] < 1e-3  # 0.18 mm
    assert cascade.metrics["attitude_error_rms"] < 1e-4
