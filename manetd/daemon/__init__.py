"""The robot daemon: one asyncio process per node that drives the sans-IO Brain from
the kernel routing table, authenticated beacons, the wheels and the laser, and the
commands that configure, start and query it (``manetd run``, ``check-config``,
``status``, ``links``, ``routes``, ``keygen``)."""
