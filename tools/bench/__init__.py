"""`swarm bench`: the paper's tables and the project's measurements, one module per mode."""
