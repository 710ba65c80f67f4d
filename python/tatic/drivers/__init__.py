"""Robot processes for real arms: each speaks tatic.state/1 and tatic.command/1 (DESIGN.md)."""
