"""Top-level ``reisom`` commands, one module each (found by discovery)."""
