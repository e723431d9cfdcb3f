"""The live team view at the base: its datagram, table and page.

Every node's daemon sends the base a small authenticated state datagram about
twice a second (:mod:`manetd.view.wire`, sent by :mod:`manetd.daemon.view_sender`);
``manetd view`` on the base (:mod:`manetd.daemon.view_server`) keeps the latest of
each (:mod:`manetd.view.table`), serves a browser page drawing the team
(:mod:`manetd.view.page`) and records what it received.
"""
