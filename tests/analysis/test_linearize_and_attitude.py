import numpy as np
import pytest

from cvdrake.analysis.attitude import attitude_eigenvalues, designed_roots
from cvdrake.analysis.linearize import linearize, modes, tangent_basis
from cvdrake.params import RigidBodyParams
from cvdrake.plants import RIGID_BODY_STATE_NAMES, RigidBodyPlant, rigid_body_state
from cvdrake.so3 import exp


def test_tangent_basis_spans_the_right_perturbations():
    R = exp([0.3, -0.2, 1.0])
    x = rigid_body_state(R=R, Omega=[0.1, 0, 0])
    E, names = tangent_basis(x, (0,), RIGID_BODY_STATE_NAMES)
    assert E.shape == (18, 12) and names[:3] == ["delta1@R11", "delta2@R11", "delta3@R11"]
    d = np.array([1e-6, -2e-6, 3e-6])
    step = rigid_body_state(R=R @ exp(d), Omega=[0.1, 0, 0]) - x
    assert np.allclose(E[:, :3] @ d, step, atol=1e-11)


# checks: (2.6)
def test_free_rigid_body_in_tangent_coordinates():
    """A free body spinning about a principal axis: the SO(3)-reduced linearisation has
    the Euler-equation eigenvalues and no trace of the restoring term's -k directions."""
    body = RigidBodyParams(J=np.diag([1.0, 2.0, 3.0]))
    plant = RigidBodyPlant(body)
    ctx = plant.CreateDefaultContext()
    w = 2.0
    ctx.SetContinuousState(rigid_body_state(Omega=[0, 0, w]))
    plant.get_input_port().FixValue(ctx, [0.0, 0.0, 0.0, 0.0])
    lin = linearize(plant, ctx, so3_offsets=(0,), names=RIGID_BODY_STATE_NAMES,
                    equilibrium=False)
    keep = [i for i, n in enumerate(lin.names) if n.startswith("Omega")]
    ev = np.linalg.eigvals(lin.A[np.ix_(keep, keep)])
    # spin about the major axis: Omega1,2 oscillate at w sqrt((J3-J1)(J3-J2)/(J1 J2))
    rate = w * np.sqrt((3.0 - 1.0) * (3.0 - 2.0) / (1.0 * 2.0))
    assert np.allclose(sorted(ev.imag), [-rate, 0.0, rate], atol=1e-9)
    assert np.all(np.abs(np.linalg.eigvals(lin.A).real) < 1e-9)  # no -k_orth modes


# checks: (6.12) (6.19) (6.23)
@pytest.mark.parametrize("law", ["exact", "6.19", "6.23"])
def test_attitude_loop_eigenvalues_are_the_designed_roots(law):
    K1, K2 = np.diag([9.0, 16.0, 4.0]), np.diag([6.0, 5.0, 3.0])
    ev, _ = attitude_eigenvalues(law, K1=K1, K2=K2)
    assert np.max(np.abs(ev - designed_roots(K1, K2))) < 1e-6
    for eigenvalue, damping, tau in modes(ev):
        assert damping > 0 and tau > 0
