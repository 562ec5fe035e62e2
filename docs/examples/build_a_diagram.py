"""Build an attitude loop by hand: the controller (6.19) around the bare rigid body on SO(3),
a constant reference, a logger on the attitude error, simulated for 6 s from 179.94 deg.

    python docs/examples/build_a_diagram.py [OUT_DIR]

Prints the attitude error Lambda at the start and at the end, and writes lambda.png.
"""

import os
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from cvdrake import so3
from cvdrake.params import RigidBodyParams
from cvdrake.plants import rigid_body_state
from cvdrake.references import constant
from cvdrake.controllers import attitude_law
from cvdrake.diagrams.attitude import add_attitude_loop


def main(out="."):
    body = RigidBodyParams()  # the satellite of §4.5: 4.493 kg
    builder = DiagramBuilder()
    controller = attitude_law("6.19", J=body.J, K1=9.0, K2=6.0)
    loop = add_attitude_loop(builder, controller, constant(np.eye(3)), vehicle=None, body=body)
    error = LogVectorOutput(loop.controller.GetOutputPort("attitude_error"), builder, 0.01)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    start = so3.exp([np.radians(179.94), 0.0, 0.0])  # almost upside down
    loop.set_state(context, rigid_body_state(R=start))
    simulator.AdvanceTo(6.0)

    log = error.FindLog(context)
    t, lam = log.sample_times(), log.data()[0]
    print(f"Lambda at t = 0: {lam[0]:.4f}, at t = {t[-1]:g} s: {lam[-1]:.2e}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.semilogy(t, np.maximum(lam, 1e-16))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("Lambda = ||I - R_d^T R||")
    ax.set_title("(6.19) from 179.94 deg, built by hand")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "lambda.png"), dpi=90)
    return lam[-1]


if __name__ == "__main__":
    main(*sys.argv[1:])
