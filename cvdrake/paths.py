"""Planar paths for path following: a transversal function alpha1 (zero exactly on the
path, 0 a regular value) and a tangential function alpha2 (the position along it), each with
its gradient and Hessian in closed form, scalar-generic (float, AutoDiffXd, Jet).

`circle_path(radius, center)`: alpha1 = (|p - c|^2 - r^2) / (2 r) (unit gradient on the path),
alpha2 = r atan2 (arc length); closed; singular at the centre (gradients dependent).
`line_path(point, direction)`: alpha1 = n.(p - p0), alpha2 = d.(p - p0).
`sinusoid_path(a, b)`: y = a cos(b x); alpha1 = y - a cos(b x), alpha2 = x (not closed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cvdrake.scalar import atan2, cos, sin, sqrt, value_of

__all__ = ["PlanarPath", "circle_path", "line_path", "sinusoid_path"]


@dataclass(frozen=True)
class PlanarPath:
    """A path in the horizontal plane (see the module doc). `kind` and its numbers."""

    kind: str
    center: np.ndarray = None
    radius: float = 1.0
    point: np.ndarray = None
    direction: np.ndarray = None
    amplitude: float = 0.0
    wavenumber: float = 0.0

    @property
    def closed(self) -> bool:
        return self.kind == "circle"

    def functions(self, x, y):
        """(alpha1, grad1, hess1, alpha2, grad2, hess2) at (x, y); grads (2,), hessians
        (2, 2) as nested tuples."""
        zero = 0.0 * x
        if self.kind == "circle":
            r = self.radius
            dx, dy = x - self.center[0], y - self.center[1]
            rho2 = dx * dx + dy * dy
            a1 = (rho2 - r * r) / (2.0 * r)
            g1 = (dx / r, dy / r)
            h1 = ((1.0 / r + zero, zero), (zero, 1.0 / r + zero))
            a2 = r * atan2(dy, dx)
            g2 = (-r * dy / rho2, r * dx / rho2)
            rho4 = rho2 * rho2
            h2 = ((2.0 * r * dx * dy / rho4, r * (dy * dy - dx * dx) / rho4),
                  (r * (dy * dy - dx * dx) / rho4, -2.0 * r * dx * dy / rho4))
            return a1, g1, h1, a2, g2, h2
        if self.kind == "line":
            n = (-self.direction[1], self.direction[0])
            px, py = x - self.point[0], y - self.point[1]
            z2 = ((zero, zero), (zero, zero))
            return (n[0] * px + n[1] * py, (n[0] + zero, n[1] + zero), z2,
                    self.direction[0] * px + self.direction[1] * py,
                    (self.direction[0] + zero, self.direction[1] + zero), z2)
        a, b = self.amplitude, self.wavenumber
        z2 = ((zero, zero), (zero, zero))
        return (y - a * cos(b * x), (a * b * sin(b * x), 1.0 + zero),
                ((a * b * b * cos(b * x), zero), (zero, zero)),
                x + zero, (1.0 + zero, zero), z2)

    def tangent_gain(self, x, y):
        """grad(alpha2) . t at (x, y), t the unit tangent (grad alpha1 turned by -pi/2) with
        the sign that makes alpha2 grow: the rate of alpha2 per metre travelled."""
        _, g1, _, _, g2, _ = self.functions(x, y)
        n = sqrt(g1[0] * g1[0] + g1[1] * g1[1])
        t = (g1[1] / n, -g1[0] / n)
        dot = g2[0] * t[0] + g2[1] * t[1]
        return dot if value_of(dot) >= 0 else -dot

    def check_point(self, x: float, y: float, name: str = "position"):
        """ValueError where the decoupling matrix [grad alpha1; grad alpha2] is singular."""
        _, g1, _, _, g2, _ = self.functions(float(x), float(y))
        det = g1[0] * g2[1] - g1[1] * g2[0]
        if not np.isfinite(det) or abs(det) < 1e-9:
            raise ValueError(f"{self.kind} path: the gradients of alpha1 and alpha2 are "
                             f"dependent at {name} ({x:.4g}, {y:.4g}): the decoupling matrix "
                             "(7.19) is singular there")


def circle_path(radius: float, center=(0.0, 0.0)) -> PlanarPath:
    """Circle of `radius` [m] about `center` (x, y)."""
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"circle path: radius must be > 0, got {radius}")
    return PlanarPath("circle", center=np.asarray(center, float), radius=float(radius))


def line_path(point=(0.0, 0.0), direction=(1.0, 0.0)) -> PlanarPath:
    """Straight line through `point` along `direction`."""
    d = np.asarray(direction, float)
    if d.shape != (2,) or np.linalg.norm(d) < 1e-12:
        raise ValueError(f"line path: direction must be a non-zero 2-vector, got {direction!r}")
    return PlanarPath("line", point=np.asarray(point, float), direction=d / np.linalg.norm(d))


def sinusoid_path(amplitude: float, wavenumber: float) -> PlanarPath:
    """The curve y = amplitude cos(wavenumber x) (the thesis' sigma(l) = (l, a cos(b l)))."""
    if not (np.isfinite(amplitude) and np.isfinite(wavenumber)):
        raise ValueError("sinusoid path: amplitude and wavenumber must be finite")
    return PlanarPath("sinusoid", amplitude=float(amplitude), wavenumber=float(wavenumber))
