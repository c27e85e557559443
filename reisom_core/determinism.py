"""Process-wide settings that make results repeatable: the same input and configuration give the same bytes.

What else keeps runs repeatable lives where it acts: every random draw uses an explicit seed or generator
(``numpy.random.default_rng(seed)``, ``torch.Generator``, ``Rotation.random(random_state=...)``), the optimizer runs
with a fixed number of torch threads (``ReconstructConfig.num_threads``), result files carry no time stamps
(``io.atomic.npz_bytes``). Across machines (another CPU, BLAS or core count) floats agree to the tolerances the
tests state, not bit for bit.
"""

from __future__ import annotations

import contextlib

# Open3D's ICP sums its normal equations in per-thread parts that are added in the order the threads finish: with
# more than one thread the same input gave poses differing in the last bits (1e-16 m), which tracking carries
# into every later frame (and which can flip a lost/kept decision). One thread makes ICP repeatable, and the same
# on any core count. Cost on the 2-core machine (busy, load ~25): 10 box frames at 320x240, 1 registration + 9
# tracking, median of 3: 1.59 s with 1 thread, 1.56 s with 2 (the clouds are a few hundred points).
OPEN3D_THREADS = 1


def deterministic_open3d() -> None:
    """Limit Open3D's parallel loops to ``OPEN3D_THREADS`` threads (process-wide, idempotent)."""
    import open3d as o3d

    if o3d.utility.get_max_threads() != OPEN3D_THREADS:
        o3d.utility.set_max_threads(OPEN3D_THREADS)


@contextlib.contextmanager
def torch_threads(n: int | None):
    """torch's intra-op threads set to ``n`` while the block runs and the previous setting restored after (also
    when it raises); ``n`` None or <= 0 leaves the setting alone."""
    if n is None or int(n) <= 0:
        yield
        return
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(previous)

