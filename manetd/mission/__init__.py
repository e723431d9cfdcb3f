"""The robot's decisions, sans-IO: ``Brain.step(now, inputs) -> outputs``."""
