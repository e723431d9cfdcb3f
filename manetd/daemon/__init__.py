"""The robot daemon: one asyncio process per node that drives the sans-IO Brain from
the kernel routing table, authenticated beacons, the wheels and the laser, and the
commands that configure, start and query it.

- :mod:`~manetd.daemon.core`: ``Daemon``, the control tick; :mod:`~manetd.daemon.parts`:
  the parts' protocols; :mod:`~manetd.daemon.snapshot`: the status snapshot;
- :mod:`~manetd.daemon.wiring`: the real parts built from a configuration (the wheels and
  the laser: :mod:`~manetd.daemon.devices`);
- :mod:`~manetd.daemon.backends`: the device backend table (config, wiring and
  ``manetd stop-wheels``, :mod:`~manetd.daemon.stop_wheels_cli`);
- :mod:`~manetd.daemon.config`: the configuration file (its sections:
  :mod:`~manetd.daemon.config_sections`); ``config_cli``:
  ``manetd check-config``;
- :mod:`~manetd.daemon.status`: the status socket (its clients:
  :mod:`~manetd.daemon.status_query`); ``status_cli``, ``links_cli``
  (with :mod:`~manetd.daemon.linktable`): ``manetd status``, ``manetd links``;
- :mod:`~manetd.daemon.ticker`, :mod:`~manetd.daemon.sdnotify`,
  :mod:`~manetd.daemon.story` (the log of the Brain's changes);
- :mod:`~manetd.daemon.recorder`, :mod:`~manetd.daemon.view_sender`: the parts that
  record the node's state and send it to the base;
- :mod:`~manetd.daemon.view_server`: ``manetd view``, the base's team view;
- ``run_cli``, ``routes_cli``, ``keys_cli``: ``manetd run``, ``manetd routes``,
  ``manetd keygen``.
"""
