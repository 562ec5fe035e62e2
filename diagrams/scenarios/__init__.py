"""The named scenarios; importing this package registers them all."""

from diagrams.scenarios import rigid_body  # noqa: F401
