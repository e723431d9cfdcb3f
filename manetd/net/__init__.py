"""Networking: routing view from the kernel table, beacon codec and transports.

- :mod:`~manetd.net.routes`: route entries -> the Brain's ``RouteView``
  (:mod:`manetd.mission.routeview`; sans-IO), ``RouteTable``.
- :mod:`~manetd.net.netlink`: ``NetlinkRouteSource`` (pyroute2).
- :mod:`~manetd.net.beacons`: the sender's ``BeaconCodec`` and ``load_team_key`` (sans-IO
  apart from the key file).
- :mod:`~manetd.net.beacons_wire`: the wire format, each field's wire form, the message schemas.
- :mod:`~manetd.net.beacons_verify`: the receiver's ``BeaconVerifier`` (sans-IO).
- :mod:`~manetd.net.beacons_fresh`: freshness: session counters, challenge and reply (sans-IO).
- :mod:`~manetd.net.transport`: ``MessageEndpoint``, the UDP ``DatagramProtocol``.
- :mod:`~manetd.net.link`: ``UdpLink``, neighbour fan-out and inbox for the daemon.
"""
