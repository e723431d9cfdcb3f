"""Network-namespace testbed: real babeld, real UDP and the real daemon per node.

Needs root. Every namespace, link and process it makes is recorded in a run state
file first, so that a failed or interrupted run is torn down by ``--cleanup`` from
that record (never by name pattern).
"""
