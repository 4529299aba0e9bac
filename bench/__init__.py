"""Speed and scale benchmarks (tables and --json)."""
