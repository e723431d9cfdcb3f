"""manetd: connectivity maintenance by a robotic mobile ad-hoc network.

One sans-IO core (``manetd.control`` and ``manetd.mission``) driven unchanged by
the asyncio daemon, the in-process simulator and the network-namespace testbed.
"""

__version__ = "0.1.0"
