"""The robot's decisions, sans-IO: ``Brain.step(now, inputs) -> outputs``; the
contract every driver steps it by is :mod:`manetd.mission.contract`."""
