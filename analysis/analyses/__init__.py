"""The analyses behind `cvdrake analyze NAME`, one module each (registered with
`cvdrake.analysis.catalogue.analysis`; a new module here is a new analysis):

| name | what it checks |
|---|---|
| `attitude-eigenvalues` | exact C_R, (6.19), (6.23) at R = R_d: eigenvalues = roots of s^2 + k2 s + k1 per axis |
| `lyapunov-attitude` | dV/dt on 10^4 states: exact law, (6.19) with scalar and anisotropic K1, the printed V (6.14) |
| `lyapunov-body-rates` | Lemma 5.6.1: V = sum J_i x_i^2 along the body rates with drag (5.14) |
| `region-of-attraction-6.23` | (6.23) from rest at sampled attitudes: converged or not, against Lambda < 2 |
| `relative-degree` | car (3.7), C_V model (4.13)/(4.16) on a circle and the spline, failed rotor (5.4)-(5.9), x-y outer loop (7.19)-(7.20) |
| `cascade-hover` | the quadrotor cascade at hover: eigenvalues of the period map, time scales, and the outer-loop bandwidth sweep (about 2.5 min) |
| `lyapunov-fro` | the F_R,Omega controller g' = -K g, examples 1-5: V = alpha abs(g)^2 / 2 + abs(log E)^2 / 2 along the loop on 2000 tracking states each, g' = -K g by time jets, the reduced dynamics' dV_r/dt on g = 0 against its closed form, where V fails (about 10 s) |
| `cascade-filters` | the hover cascade closed on each attitude filter: its period map against the filter-free one and the filter's closed-form modes, time scales, and the complementary filter's gains swept to where the cascade is lost (about 20 s) |
| `loop-margins` | gain, phase and delay margins and the peaks of S and T of the attitude loop (broken at its held torque) and of the hover cascade's outer loop (at its held command) for each compared controller, checked in the time domain (about 3 min) |
| `lyapunov-cascade` | the hover cascade: V = z^T P z from the discrete Lyapunov equation of its period map, V's decrease over one period on 10^4 sampled states of the nonlinear loop (on dask), the largest sublevel set without a violation and its extent (about 1 min) |
"""
