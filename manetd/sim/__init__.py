"""In-process simulator of a whole mission, driving the same Brain as the daemon.

Separate small parts, so that the namespace testbed can reuse the world and the radio
in real time with real babeld instead of the routing model:

- :mod:`manetd.sim.world`: :class:`~manetd.sim.world.World` (true poses, bodies,
  physics, ``set_wheels``/``step``, ``scan(node)`` -> URG ranges in m, inf = none);
- :mod:`manetd.sim.laser`, :mod:`manetd.sim.kinematics`, :mod:`manetd.sim.odometry`;
- :mod:`manetd.sim.radio`: ``quality(xy)`` -> per-pair delivery ratio, and
  ``pair_delivery`` for a link emulator;
- :mod:`manetd.sim.routing`: the link-state daemon model (per-node RouteView; its
  timers :mod:`manetd.sim.routing_timers`), olsrd's; babeld's on it in
  :mod:`manetd.sim.babel_routing`;
- :mod:`manetd.sim.traffic`: Brain messages over the radio, agent telemetry;
- :mod:`manetd.sim.scenario`: scenario files; :mod:`manetd.sim.runner`: the loop
  (built by :mod:`manetd.sim.build`, poses from :mod:`manetd.sim.pose_sources`,
  figures in :mod:`manetd.sim.run_metrics`);
- :mod:`manetd.sim.trace`, :mod:`manetd.sim.report`, :mod:`manetd.sim.plots`,
  :mod:`manetd.sim.cli` (``manetd sim``).
"""
