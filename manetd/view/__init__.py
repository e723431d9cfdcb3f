"""The live team view at the base.

Every node's daemon sends the base a small authenticated state datagram about
twice a second (:mod:`manetd.daemon.view_sender`, :mod:`manetd.view.wire`); ``manetd
view`` on the base keeps the latest of each (:mod:`manetd.view.table`), serves a
browser page drawing the team and records what it received
(:mod:`manetd.daemon.view_server`).
"""
