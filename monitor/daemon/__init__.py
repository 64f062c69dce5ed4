"""The daemon: samples in, alerts out, live (``live``) or from a log (``replay``).

``engine`` runs samples through the streaming pipeline, the model and the decision rule, for both;
``link`` holds the MAVLink codec and transports, ``mavout`` what the monitor sends the vehicle
(``egress`` the fixed list of what it may send), ``startup`` the model checks before it starts,
``metrics`` the Prometheus metrics, ``sdnotify`` systemd's notify protocol and ``config`` the
daemon's config tree (CLI > environment > file > defaults).
"""
