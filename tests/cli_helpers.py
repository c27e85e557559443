"""Helpers of the tests that run the ``reisom`` CLI as a child process on a small synthetic sequence.

``tests/`` is on ``sys.path`` (its conftest.py sits there, pytest's default import mode), so any test module can
``from cli_helpers import ...``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

# A short optimizer budget and a coarse SDF: enough for a 12-frame sequence, a few seconds per run.
FAST_OPTIMIZER = ["--set", "interaction.steps=30", "--set", "grasping.steps=30", "--set", "sdf_resolution=32"]


def reisom(*args: str, timeout: float = 300, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``reisom ARGS...`` in a new interpreter, on loopback, its output captured, stdin closed."""
    env = {**(os.environ if env is None else env), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    return subprocess.run([sys.executable, "-m", "reisom_nodes.cli.main", *args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, env=env)


def write_small_synth(out: Path, *, seed: int = 2, **config) -> "object":
    """A 12-frame 96x72 synthetic box lift (open hand model) written to ``out``; returns the sequence."""
    from reisom_core import synth

    fields = dict(object="box", frames=12, width=96, height=72, task="lift", seed=seed, hand_model="open")
    fields.update(config)
    seq = synth.generate_sequence(synth.SynthConfig(**fields))
    synth.write_synth_dir(out, seq)
    return seq
