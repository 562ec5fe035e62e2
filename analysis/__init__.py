"""Analyses of the project's systems and closed loops: linearisation, Lyapunov checks,
relative degree and decoupling matrices (built on `cvdrake` and `diagrams`)."""
