"""Measures the hand model's forward+backward time for a batch of frames (``python -m reisom_core.hand.timing``)."""

from __future__ import annotations

import argparse
import time

import torch

from reisom_core.hand.model import load_hand_model


def time_forward_backward(frames: int = 133, repeats: int = 20, kind: str = "open", normals: bool = True,
                          threads: int | None = None) -> dict[str, float]:
    """Median seconds of one forward (vertices, joints[, normals]) + backward over ``frames`` frames.

    Reports wall time and this process's CPU time (all threads): on a shared machine the CPU time is the steadier.
    """
    if threads:
        torch.set_num_threads(threads)
    model = load_hand_model("right", kind=kind)
    g = torch.Generator().manual_seed(0)
    pose = (0.3 * torch.randn(frames, 48, generator=g)).requires_grad_(True)
    betas = torch.zeros(10, requires_grad=True)
    transl = torch.zeros(frames, 3, requires_grad=True)
    times, cpu = [], []
    for _ in range(repeats + 3):
        t0, c0 = time.perf_counter(), time.process_time()
        out = model(pose, betas, transl)
        loss = out.vertices.square().sum() + out.joints.square().sum()
        if normals:
            loss = loss + model.vertex_normals(out.vertices)[..., 1].sum()
        loss.backward()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        pose.grad = betas.grad = transl.grad = None
    times, cpu = sorted(times[3:]), sorted(cpu[3:])
    return {"frames": frames, "vertices": model.num_vertices, "median_s": times[len(times) // 2], "min_s": times[0],
            "cpu_median_s": cpu[len(cpu) // 2], "threads": torch.get_num_threads()}


def _main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=133)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--kind", default="open", choices=["open", "mano", "auto"])
    p.add_argument("--no-normals", action="store_true")
    p.add_argument("--threads", type=int, default=None)
    a = p.parse_args()
    r = time_forward_backward(a.frames, a.repeats, a.kind, not a.no_normals, a.threads)
    print(f"{a.kind} hand, {r['vertices']} vertices, {r['frames']} frames, {r['threads']} threads: forward+backward"
          f"{'' if a.no_normals else ' (with normals)'}: wall median {1e3 * r['median_s']:.1f} ms (min "
          f"{1e3 * r['min_s']:.1f} ms), process CPU time median {1e3 * r['cpu_median_s']:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
