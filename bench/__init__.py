"""Benchmarks (`studio bench NAME`): each prints a table and writes bench/results/NAME.json
in the shape of docs/metrics.md."""
