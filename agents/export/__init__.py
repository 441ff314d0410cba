"""A trained run as a controller that needs neither this project nor torch: ONNX export."""
