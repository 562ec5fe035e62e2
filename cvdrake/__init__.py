"""cvdrake: the library layer — SO(3) math, parameter sets and Drake systems.

Frame convention (the whole project): inertial z points down, gravity is `+g e3`, thrust
acts along `-R e3`; Euler angles are z-y-x, `R = Rz(psi) Ry(theta) Rx(phi)`.
"""

__version__ = "0.1.0"
