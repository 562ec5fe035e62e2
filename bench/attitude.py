"""Attitude loop speed: per-call cost of each class-C_R controller and the realtime factor of
the flips scenarios at 1 kHz (`local-flips` for (6.23), whose domain excludes the start of
`attitude-flips`).

Run: `python bench/attitude.py [--duration S] [--calls N]`. Prints its figures and exits 0.
"Compiled" for a controller means its symbolic form evaluated by a C++ SymbolicVectorSystem
(`cvdrake.compiled.compile_system`); for the loop, the vehicle's continuous core.
"""

import argparse
import time

import numpy as np

from cvdrake import diagrams
from cvdrake import so3
from cvdrake.compiled import compile_system
from cvdrake.controllers import AlmostGlobalController, ExactCRController, LocalController
from cvdrake.params import RigidBodyParams


def per_call_us(system, calls):
    ctx = system.CreateDefaultContext()
    system.GetInputPort("R").FixValue(ctx, so3.exp([0.3, 0.2, 0.1]).reshape(9))
    system.GetInputPort("reference").FixValue(
        ctx, np.r_[so3.exp([0.1, 0.5, 0.2]).reshape(9), 0.5, 0.1, 0.0, 0.1, 0.0, 0.2])
    port = system.GetInputPort("Omega")
    start = time.perf_counter()
    for i in range(calls):
        port.FixValue(ctx, [0.1, 0.2, 0.3 + 1e-6 * i])  # a new input: no cached result
        system.GetOutputPort("torque").Eval(ctx)
    return (time.perf_counter() - start) / calls * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=5.0, help="simulated seconds")
    parser.add_argument("--calls", type=int, default=500, help="controller calls to time")
    args = parser.parse_args()
    body = RigidBodyParams()
    controllers = [
        ("(6.19) almost global", AlmostGlobalController(J=body), True),
        ("(6.23) local", LocalController(J=body), True),
        ("exact C_R, f = log(R_d^T R)", ExactCRController("6.4.2", J=body), False),
        ("exact C_R, f = R_d^T R - R^T R_d", ExactCRController("6.4.3", J=body), False),
    ]
    for label, ctrl, compilable in controllers:
        line = f"{label:34s} per call: python {per_call_us(ctrl, args.calls):7.0f} us"
        if compilable:
            line += f"   compiled {per_call_us(compile_system(ctrl), args.calls):7.0f} us"
        print(line)
    for scenario, law in (("attitude-flips", "6.19"), ("local-flips", "6.23"),
                          ("attitude-flips", "exact")):
        for plant in ("python", "compiled"):
            r = diagrams.run(scenario, {"attitude.law": law, "plant": plant,
                                        "engine": "reference"},
                             duration=args.duration, progress=False)
            print(f"{scenario}, controller {law:5s}, vehicle core {plant:8s}: realtime "
                  f"factor {r.realtime_factor:5.2f}  (final Lambda "
                  f"{r.metrics['final_attitude_error']:.1e})")


if __name__ == "__main__":
    main()
