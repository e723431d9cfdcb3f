"""What ``manetd run`` records of its own state, and how recordings are read back.

Daemon-side IO only (the sans-IO core knows nothing of it):

- :mod:`manetd.recording.schemas`: the MCAP channels, their JSON schemas and
  message builders (Foxglove's well-known ``foxglove.PoseInFrame``,
  ``foxglove.LaserScan``, ``foxglove.Log``, and ``manetd.NodeState`` /
  ``manetd.LinkTable`` for what has no well-known schema);
- :mod:`manetd.recording.files`: one node's MCAP files, rotation, limits and
  free-space checks;
- :mod:`manetd.daemon.recorder`: the daemon's part that samples every tick and
  writes on a thread of its own;
- :mod:`manetd.recording.reader`: a recording read back, damage named, nothing
  before it lost;
- :mod:`manetd.telemetry.mission_report`: ``manetd report``, the simulator's metrics and
  plots from the nodes' recordings.
"""
