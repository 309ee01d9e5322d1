"""The offline programs around the controller: CLI, demo, benchmarks, sweep, gains, figures, peer."""
