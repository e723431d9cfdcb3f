"""The robot's decisions, sans-IO: ``Brain.step(now, inputs) -> outputs``; the
contract every driver steps it by is :mod:`manetd.mission.contract`, and its
routing input, :class:`~manetd.mission.routeview.RouteView`, is
:mod:`manetd.mission.routeview` (the daemon fills it from netlink,
:mod:`manetd.net.routes`; the simulator from its routing model)."""
