"""Developer tools: the benchmark runner (bench.py) and the other thin fronts over server/."""
