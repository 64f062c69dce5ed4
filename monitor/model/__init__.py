"""The model and what it is judged against: ONNX inference, calibrations, the in-flight baseline.

``infer`` loads an ONNX model and its metadata and predicts severities with intervals (and picks
the shipped model for a vehicle); ``calibrate`` makes and applies an airframe's healthy baseline
(``fdi-monitor calibrate``); ``baseline`` learns a flight's own baseline in the air. Imports
``monitor.pipeline`` and ``monitor.logs``, never the daemon.
"""
