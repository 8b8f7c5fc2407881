"""Developer tools: the benchmark runner (bench/) and the other thin fronts over server/."""
