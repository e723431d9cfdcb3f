"""A route source fed by hand, for tests: :class:`FakeRouteSource` gives the
interface of :class:`manetd.net.netlink.NetlinkRouteSource` (``RouteSource``) over a
:class:`manetd.net.routes.RouteTable` that the test fills."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from manetd.mission.messages import NodeId
from manetd.net.netlink import PublishedRoutes, ViewCallback
from manetd.net.routes import RTM_DELROUTE, RTM_NEWROUTE, RouteEntry, RouteEvent, RouteFilter, RouteTable


class FakeRouteSource(PublishedRoutes):
    """A :class:`RouteSource` fed by hand with :class:`RouteEntry` lists (daemon tests, simulator).

    Use :mod:`manetd.testing.routeshapes` to build the entries babeld and olsrd really write.
    """

    def __init__(self, roster: Mapping[str, NodeId], flt: RouteFilter, entries: Iterable[RouteEntry] = (),
                 *, self_id: NodeId | None = None, on_change: ViewCallback | None = None) -> None:
        table = RouteTable(roster, flt, self_id=self_id)
        table.reset(entries)
        super().__init__(table, on_change)
        self._started = False
        self._closed = False

    async def open(self) -> None:
        if not self._started:
            self._started = True
            self.stats.dumps += 1

    async def run(self) -> None:
        """Nothing to follow: changes come from the test's calls."""

    async def start(self) -> None:
        await self.open()

    def set_routes(self, entries: Iterable[RouteEntry]) -> None:
        """Replace the whole table, as a re-dump does."""
        self.stats.dumps += 1
        self._table.reset(entries)
        self._publish()

    def add(self, entry: RouteEntry) -> None:
        """An RTM_NEWROUTE event."""
        self.stats.events += 1
        if self._table.apply(RouteEvent(RTM_NEWROUTE, entry)):
            self._publish()

    def delete(self, entry: RouteEntry) -> None:
        """An RTM_DELROUTE event."""
        self.stats.events += 1
        if self._table.apply(RouteEvent(RTM_DELROUTE, entry)):
            self._publish()

    def _live(self) -> bool:
        """Views are broadcast between :meth:`open` and :meth:`close` (the table may
        be filled before)."""
        return self._started and not self._closed

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._changes.close()
