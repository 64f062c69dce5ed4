"""training: datasets through the monitor pipeline, the CNNs, honest evaluation, ONNX export."""
