"""Test helpers for the hand tests: the fake MANO arrays / official-structure pkl of reisom_core.bench.faults."""

from reisom_core.bench.faults.fake_mano import make_fake_mano, write_fake_mano_pkl

__all__ = ["make_fake_mano", "write_fake_mano_pkl"]
