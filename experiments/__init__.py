"""Studies of SPEC.md as registered experiments, and the ``plantlab`` CLI."""
