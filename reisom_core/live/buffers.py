"""The optimizer's buffered messages -> a reconstruction, with no ROS: the per-frame inputs (camera_info, /tf,
object pose, hand estimates: CDR bytes by topic name and header stamp) and the once-per-sequence ones (object
model, scene cloud) are assembled into a PerceptionSequence by reisom_core.io's bag reader (the code path the
offline graph uses, so live topics and bags are validated identically) and reconstructed.

Live, the stages skip frames, so the buffers are first put on one timeline (``align_buffers``:
``reisom_core.live.align_live_timeline``, serialized again as the per-frame messages). ``reconstruct_buffers``
is one job; the live optimizer runs it in its run worker (``reisom_core.live.run_worker``: another process, so a
window's reconstruction neither holds the node's interpreter nor competes with the hand stage at its priority),
the offline one in its own process.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from reisom_core import topics as T
from reisom_core.determinism import torch_threads
from reisom_core.errors import InputError
from reisom_core.io import BagWriter, convert
from reisom_core.io.cdr import deserialize, serialize
from reisom_core.perception.stage_alignment import AlignmentConfig

# Per-frame inputs of the optimizer (header stamp = image stamp), and its once-per-sequence inputs.
PER_FRAME = (T.CAMERA_INFO, T.TF, T.OBJECT_POSE, T.HAND_ESTIMATES)
ONCE = (T.OBJECT_MODEL, T.SCENE_CLOUD)

Buffers = dict[str, dict[int, bytes]]  # topic name -> header stamp (ns) -> CDR message
OnceBuffers = dict[str, tuple[int, bytes]]  # topic name -> (header stamp, CDR message)


@dataclass
class HandModelSpec:
    """Which hand model a job loads (``reisom_core.hand.load_hand_model``): kind, MANO folder, torch dtype name."""

    kind: str = "auto"
    mano_dir: str | None = None
    dtype: str = "float32"


@dataclass
class RunJob:
    """One reconstruction of buffered messages: a live window (``carry`` from the previous one), the live final
    run (``carry`` with the stream's world frame only) or an offline run (``timeline`` None: no alignment)."""

    per_frame: Buffers
    once: OnceBuffers
    config: Any  # reisom_core.optim.ReconstructConfig
    side: str | None = None  # the configured hand side (None: the one that manipulates the object)
    carry: Any = None  # reisom_core.optim.window_carry.WindowCarry, or None
    carried_side: str | None = None  # the side the earlier windows reconstructed (its carry is dropped otherwise)
    timeline: str | None = None  # live: "camera" or "hand" (align_buffers); None: the buffers as they are
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    hand_model: HandModelSpec = field(default_factory=HandModelSpec)
    label: str = "run"  # for log lines
    nice: int | None = None  # the run worker's priority for this job (None: its own; reisom_core.live.run_worker)
    threads: int | None = None  # torch's intra-op threads for the whole job (None: the process's setting); the
    # run worker's live windows use 1: the optimization stages already run on ``config.num_threads`` (1), and on
    # the rest of reconstruct() (camera track, hand model evaluations, world frame) a second thread cost more CPU
    # than it saved wall time (its spin-wait) while the hand stage needs the other core


@dataclass
class RunOutcome:
    """What a job returns: the result, its report details, the sequence's object (the result's markers need its
    mesh) and the warnings to log."""

    result: Any  # reisom_core.types.ReconstructionResult
    details: dict[str, Any]
    obj: Any  # reisom_core.types ObjectTrack of the sequence (object_id, mesh)
    log_warnings: list[str] = field(default_factory=list)
    seconds: float = 0.0  # the job's wall time where it ran
    prepare_s: float = 0.0  # of it: the buffers aligned (live) and assembled into a sequence
    optimize_s: float = 0.0  # of it: reconstruct()
    cpu_s: float = 0.0  # the CPU seconds of the job where it ran (process time)
    queue_s: float = 0.0  # the wait for the run worker before the job was sent (set by RunWorker.run)
    modules_imported: int = 0  # modules the job imported first (a warmed-up run worker: 0; each costs CPU)


def scene_cam(raw: bytes) -> np.ndarray:
    """The scene -> camera transform of a /tf message of the scene stage."""
    msg = deserialize(raw, T.TF.msgtype, where=f"topic {T.TF.name}")
    for tf in convert.tf_message_to_transforms(msg, T.TF.name):
        if tf.parent == T.FRAME_SCENE and tf.child == T.FRAME_CAMERA:
            return tf.T_parent_child
    raise InputError(f"{T.TF.name}: no {T.FRAME_SCENE} -> {T.FRAME_CAMERA} transform")


def align_buffers(per_frame: Buffers, timeline: str, alignment: AlignmentConfig) -> tuple[Buffers, list[str]]:
    """The live buffers on one timeline (``align_live_timeline``, ``timeline``): decoded, aligned, and serialized
    again as the per-frame messages of the reconstruction's input. Returns them and notes."""
    from reisom_core.live.timeline import align_live_timeline

    hand_frames = per_frame[T.HAND_ESTIMATES.name]
    infos = per_frame[T.CAMERA_INFO.name]
    tfs, poses = per_frame[T.TF.name], per_frame[T.OBJECT_POSE.name]
    tf_stamps, pose_stamps = sorted(tfs), sorted(poses)
    line = align_live_timeline(
        np.array(sorted(hand_frames), np.int64), np.array(sorted(infos), np.int64),
        np.array(tf_stamps, np.int64), np.array([scene_cam(tfs[s]) for s in tf_stamps]).reshape(-1, 4, 4),
        np.array(pose_stamps, np.int64),
        np.array([convert.pose_stamped_to_T(deserialize(poses[s], T.OBJECT_POSE.msgtype), T.OBJECT_POSE.name)
                  for s in pose_stamps]).reshape(-1, 4, 4), timeline, alignment)
    out: Buffers = {t.name: {} for t in PER_FRAME}
    for k, stamp in enumerate(line.stamps_ns.tolist()):
        info = int(line.info_stamps_ns[k])
        intr = convert.msg_to_intrinsics(deserialize(infos[info], T.CAMERA_INFO.msgtype), T.CAMERA_INFO.name)
        out[T.CAMERA_INFO.name][stamp] = serialize(convert.intrinsics_to_msg(intr, stamp), T.CAMERA_INFO.msgtype)
        out[T.TF.name][stamp] = serialize(convert.T_to_tf_message(line.T_scene_cam[k], stamp, T.FRAME_SCENE,
                                                                  T.FRAME_CAMERA), T.TF.msgtype)
        T_co = line.T_cam_obj[k] if line.object_valid[k] else None
        out[T.OBJECT_POSE.name][stamp] = serialize(convert.T_to_pose_stamped(T_co, stamp, T.FRAME_CAMERA),
                                                   T.OBJECT_POSE.msgtype)
        out[T.HAND_ESTIMATES.name][stamp] = hand_frames[stamp] if line.hand_processed[k] else serialize(
            convert.hand_estimates_to_msg([], stamp, T.FRAME_CAMERA), T.HAND_ESTIMATES.msgtype)
    return out, line.notes


def sequence_from_buffers(per_frame: Buffers, once: OnceBuffers, side: str | None = None, name: str = "live"):
    """The PerceptionSequence of the buffered messages (through a temporary bag and io's bag reader)."""
    from reisom_core.io.sequence_bag import read_perception_sequence

    with tempfile.TemporaryDirectory(prefix="reisom_optimizer_") as tmp:
        path = Path(tmp) / "perception.mcap"
        with BagWriter(path, compression="none") as bag:
            for topic, (stamp, raw) in sorted(once.items()):
                bag.add(topic, T.by_name(topic).msgtype, raw, stamp)
            for topic, by_stamp in per_frame.items():
                for stamp in sorted(by_stamp):
                    bag.add(topic, T.by_name(topic).msgtype, by_stamp[stamp], stamp)
        try:
            return read_perception_sequence(path, side=side, name=name)
        except InputError as exc:
            raise InputError(str(exc).replace(str(path), "the optimizer's input topics")) from None


def reconstruct_buffers(job: RunJob, hand_model: Callable[[str], Any],
                        progress: Callable[[str, int, int], None] | None = None) -> RunOutcome:
    """Run one job: align (live), assemble the sequence, reconstruct with ``hand_model(side)``'s model. A carry
    whose side is not the sequence's hand is dropped (its world frame kept), with a warning. ``job.threads``:
    torch's threads while it runs (restored after)."""
    if job.threads is not None and int(job.threads) < 1:
        raise InputError(f"run job {job.label!r}: threads must be >= 1, got {job.threads}")
    with torch_threads(job.threads):
        return _reconstruct_buffers(job, hand_model, progress)


def _reconstruct_buffers(job: RunJob, hand_model: Callable[[str], Any],
                         progress: Callable[[str, int, int], None] | None) -> RunOutcome:
    import sys
    import time

    from reisom_core.configio import to_dict
    from reisom_core.optim.reconstruct import reconstruct

    t0, cpu0, modules = time.monotonic(), time.process_time(), len(sys.modules)
    per_frame, notes = job.per_frame, []
    if job.timeline is not None:
        per_frame, notes = align_buffers(per_frame, job.timeline, job.alignment)
    sequence = sequence_from_buffers(per_frame, job.once, job.side)
    carry, warnings = job.carry, []
    if carry is not None and carry.stamps_s.size and job.carried_side not in (None, sequence.hand.side):
        from reisom_core.optim.window_carry import WindowCarry

        warnings.append(f"the window's hand is a {sequence.hand.side} hand, the earlier windows' a "
                        f"{job.carried_side} one: its grasp and hand are not carried over")
        carry = WindowCarry(T_world_scene=carry.T_world_scene)
    model = hand_model(sequence.hand.side)
    t1 = time.monotonic()
    result = reconstruct(sequence, job.config, hand_model=model, progress=progress, carry=carry)
    t2 = time.monotonic()
    details = {"losses": result.losses, "timings_s": result.timings_s, "warnings": notes + list(result.warnings),
               "evidence_gate": result.evidence_gate, "camera_track": result.camera_track,
               "hand_model": result.hand_model, "config": to_dict(job.config)}
    return RunOutcome(result, details, sequence.obj, warnings, time.monotonic() - t0, prepare_s=t1 - t0,
                      optimize_s=t2 - t1, cpu_s=time.process_time() - cpu0,
                      modules_imported=len(sys.modules) - modules)


__all__ = ["Buffers", "HandModelSpec", "ONCE", "OnceBuffers", "PER_FRAME", "RunJob", "RunOutcome",
           "align_buffers", "reconstruct_buffers", "scene_cam", "sequence_from_buffers"]
