"""World files that ship with nomad_pymunk (``nomad-sim worlds`` lists them)."""
