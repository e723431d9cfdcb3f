"""The robot's decisions, sans-IO: ``Brain.step(now, inputs) -> outputs``; the
contract every driver steps it by is :mod:`manetd.mission.contract`, and its
routing input, :class:`~manetd.mission.routeview.RouteView`, is
:mod:`manetd.mission.routeview` (the daemon fills it from netlink,
:mod:`manetd.net.routes`; the simulator from its routing model).

:mod:`~manetd.mission.brain` holds the Brain's shared state and its tick; the
behaviours are :mod:`~manetd.mission.agent` (the agent), :mod:`~manetd.mission.relay`
and :mod:`~manetd.mission.relayhelp` (support robots and their help requests) and
:mod:`~manetd.mission.stuck` (the bypass); messages come in by
:mod:`~manetd.mission.inbox`, links are judged by :mod:`~manetd.mission.linkview`."""
