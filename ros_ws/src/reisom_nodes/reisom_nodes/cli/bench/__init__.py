"""``reisom bench <name>`` benchmarks, one module each (found by discovery)."""
