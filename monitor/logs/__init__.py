"""Log and MAVLink readers: bytes in, canonical streams out (``LogData``, ``Sample``).

``dataflash`` indexes and decodes DataFlash ``.bin`` records by the log's own FMT (and writes them,
for the simulator); ``decode`` is the one table from raw message types to canonical streams and
units, used on whole arrays and on single live messages; ``readers`` opens a ``.bin`` or ``.tlog``
(``load_log``, ``read_bin``, ``iter_log_samples``); ``logdata`` defines the streams. Nothing here
knows about states, models or the daemon.
"""
