"""Networking: routing view from the kernel table, beacon codec and transports.

- :mod:`~manetd.mission.routeview`: ``RouteView``, the Brain's routing input (pure data).
- :mod:`~manetd.net.routes`: route entries -> ``RouteView`` (sans-IO), ``RouteTable``.
- :mod:`~manetd.testing.routeshapes`: the route entries babeld and olsrd write (tests, fakes).
- :mod:`~manetd.net.netlink`: ``NetlinkRouteSource`` (pyroute2).
- :mod:`~manetd.net.beacons`: wire form of the messages: ``BeaconCodec``, ``BeaconVerifier``,
  ``load_team_key`` (sans-IO apart from the key file).
- :mod:`~manetd.net.beacons_fresh`: freshness: session counters, challenge and reply (sans-IO).
- :mod:`~manetd.net.transport`: ``MessageEndpoint``, the UDP ``DatagramProtocol``.
- :mod:`~manetd.net.link`: ``UdpLink``, neighbour fan-out and inbox for the daemon.
- :mod:`~manetd.daemon.routes_cli`: ``manetd routes [--json]``.
"""
