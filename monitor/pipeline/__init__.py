"""The one state pipeline: canonical streams -> fixed-rate in-flight states -> model windows.

``frames`` holds ArduPilot's motor layouts and detects the frame; ``config`` the pipeline's
settings; ``params`` a log's parameters through time; ``resample`` the
arithmetic shared by the batch and streaming paths (grid, cleaning, brackets, interpolation);
``timeline`` builds a log's states (``build_timeline``) and reads its frame and rotor channel;
``window`` cuts windows from a timeline (batch) or from live samples (``StreamingPipeline``), the
same arithmetic either way; ``plausibility`` checks each input channel (frozen, stopped, out of
range, not finite) for the reason a state may not be judged. Imports only ``monitor.logs``.
"""
