"""The named scenarios; importing this package registers them all."""

from diagrams.scenarios import rigid_body, vehicles  # noqa: F401
