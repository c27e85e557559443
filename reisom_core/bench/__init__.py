"""Benchmarks of reisom_core, run by ``reisom bench NAME`` (never part of the test suite)."""
