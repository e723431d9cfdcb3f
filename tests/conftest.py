"""Shared fixtures. Subsystem fixtures live in each tests/<area>/conftest.py."""

from hypothesis import settings

# property tests explore with a fixed seed: a CI run is the same run everywhere (a
# failure found once is found again), as the fuzz tests of each parser require
settings.register_profile("manetd", derandomize=True, print_blob=True)
settings.load_profile("manetd")
