"""The MCAP recording format: what ``manetd run`` writes of its own state (the
daemon's part that samples every tick is :mod:`manetd.daemon.recorder`), and how
recordings are read back (``manetd report``: :mod:`manetd.telemetry.mission_report`).

IO only (the sans-IO core knows nothing of it):

- :mod:`manetd.recording.schemas`: the MCAP channels, their JSON schemas and
  message builders (Foxglove's well-known ``foxglove.PoseInFrame``,
  ``foxglove.LaserScan``, ``foxglove.Log``, and ``manetd.NodeState`` /
  ``manetd.LinkTable`` for what has no well-known schema);
- :mod:`manetd.recording.files`: one node's MCAP files, rotation, limits and
  free-space checks;
- :mod:`manetd.recording.section`: the configuration's ``recording:`` section;
- :mod:`manetd.recording.reader`: a recording read back, damage named, nothing
  before it lost.
"""
