"""Test support that production code never imports (``tests/test_layout.py`` checks
that nothing outside this package does):

- :mod:`~manetd.testing.daemon_harness`: a whole daemon process against fake devices;
- :mod:`~manetd.testing.routeshapes`: the route entries babeld and olsrd write;
- :mod:`~manetd.testing.fake_routes`: ``FakeRouteSource``, a route source fed by hand;
- :mod:`~manetd.testing.async_devices`: ``AsyncUrg``, ``AsyncKhepera``, the drivers
  from an asyncio loop.
- :mod:`~manetd.testing.beacon_node`: one node's message link as ``manetd run`` builds
  it, beaconing and counting whom it hears (namespace tests).
"""
