"""Benchmarks of the pumpwear toolkit (run as ``python -m benchmarks.<name>``)."""
