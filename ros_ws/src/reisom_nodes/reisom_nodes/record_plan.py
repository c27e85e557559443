"""What an offline run's recording must hold, per recorded topic, derived from the run's plan, and the check of a
finished recording against it: every recorded topic count is checked, not assumed.

Who publishes what in an offline run (``reisom reconstruct`` / ``perceive``):

- the player: every message of each replayed topic, as many as the input bag has (the frame plan checked the
  per-frame ones up front), and one end-of-sequence marker;
- each computed perception stage: one message per frame on its per-frame outputs, its latched outputs once
  (the scene cloud also every ``cloud_every_frames`` frames when that is set);
- the optimizer: one hand state and one hand mesh marker per reconstructed frame, the object mesh marker, the
  world -> scene transform, the grasp event, the trajectory and its run report once, and the world -> object
  transforms of the frames whose object pose is known (how many it sent is in its run report).

A shortfall (messages lost between publisher and recorder, a recording closed before the last ones arrived) or an
excess (a stale or foreign publisher on the run's domain, a stage publishing twice) fails the run with a message
naming each topic, what the plan expects and what was recorded, instead of a result bag that silently lacks or
mixes messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from reisom_core import topics as T


@dataclass(frozen=True)
class Expected:
    """How many messages one topic must have: exactly ``low`` when ``low == high``, else ``low..high``."""

    low: int
    high: int

    def admits(self, n: int) -> bool:
        return self.low <= n <= self.high

    def __str__(self) -> str:
        return str(self.low) if self.low == self.high else f"{self.low}..{self.high}"

    def to_json(self) -> int | list[int]:
        return self.low if self.low == self.high else [self.low, self.high]


@dataclass
class RecordPlan:
    """Per recorded topic: the expected count and who publishes it. Topics not in the plan must stay empty."""

    recorded: tuple[str, ...]  # the topics the recorder subscribes to
    topics: dict[str, Expected] = field(default_factory=dict)
    sources: dict[str, list[str]] = field(default_factory=dict)

    def add(self, topic: str, count: int, source: str, high: int | None = None) -> None:
        """``source`` publishes ``count`` (up to ``high``) messages on ``topic`` (ignored when not recorded)."""
        if topic not in self.recorded:
            return
        old = self.topics.get(topic, Expected(0, 0))
        self.topics[topic] = Expected(old.low + count, old.high + (count if high is None else high))
        self.sources.setdefault(topic, []).append(source)

    def expected(self, topic: str) -> Expected:
        return self.topics.get(topic, Expected(0, 0))

    def reached(self, counts: dict[str, int]) -> bool:
        """Whether every topic has at least its expected count (the recording may be closed)."""
        return all(counts.get(t, 0) >= e.low for t, e in self.topics.items())

    def mismatches(self, counts: dict[str, int]) -> list[str]:
        """``TOPIC: expected E, got N (from SOURCES)`` for each topic whose count the plan does not admit."""
        out = []
        for topic in sorted(set(self.topics) | {t for t, n in counts.items() if n}):
            e, n = self.expected(topic), counts.get(topic, 0)
            if not e.admits(n):
                who = ", ".join(self.sources.get(topic, [])) or "no publisher of this run"
                out.append(f"{topic}: expected {e}, got {n} (from {who})")
        return out

    def check(self, counts: dict[str, int]) -> None:
        """GraphError naming every topic whose recorded count the plan does not admit."""
        from reisom_nodes.graph import GraphError

        bad = self.mismatches(counts)
        if bad:
            more = any(counts.get(t, 0) > self.expected(t).high for t in set(counts) | set(self.topics))
            less = any(counts.get(t, 0) < e.low for t, e in self.topics.items())
            why = " and ".join(w for w, on in (("messages were lost on the way to the recorder", less),
                                                ("messages from outside the run's plan arrived (a stale or "
                                                 "foreign publisher, or a node publishing twice)", more)) if on)
            raise GraphError(f"the recording does not match the run's plan: {'; '.join(bad)}. {why[0].upper()}"
                             f"{why[1:]}; nothing was kept. Rerun (on a less loaded machine if it repeats)")

    def to_json(self, counts: dict[str, int]) -> dict[str, Any]:
        """For summary.json: per topic, expected and recorded."""
        names = sorted(set(self.topics) | {t for t, n in counts.items() if n})
        return {t: {"expected": self.expected(t).to_json(), "recorded": counts.get(t, 0)} for t in names}


def perception_plan(plan: Any, input_counts: dict[str, int], frames: int, recorded: tuple[str, ...],
                    stage_parameters: dict[str, dict[str, Any]] | None = None,
                    partial: bool = False) -> RecordPlan:
    """The player's and the computed stages' part of a run's recording (``plan``: stages.Plan of the run).
    ``partial``: a partial result is accepted, so a computed per-frame output may lack frames."""
    from reisom_nodes.stages import stages_for

    out = RecordPlan(tuple(recorded))
    for topic in plan.player_topics:
        out.add(topic, int(input_counts.get(topic, 0)), "player (input bag)")
    out.add(T.END_OF_SEQUENCE.name, 1, "player (end of sequence)")
    table = stages_for(plan.depth_source)
    params = stage_parameters or {}
    for kind in plan.run:
        for topic in table[kind].outputs:
            if topic.qos != "latched":
                out.add(topic.name, 0 if partial else frames, f"stage {kind}", frames)
            elif topic == T.SCENE_CLOUD and int(params.get(kind, {}).get("cloud_every_frames", 0) or 0) > 0:
                n = frames // int(params[kind]["cloud_every_frames"])  # + the end-of-sequence cloud, unless the
                out.add(topic.name, max(1, n), f"stage {kind}", n + 1)  # last periodic one coincides with it
            else:
                out.add(topic.name, 1, f"stage {kind}")
    return out


def add_optimizer(out: RecordPlan, frames_reconstructed: int, published: dict[str, int] | None,
                  publish_markers: bool = True) -> None:
    """The optimizer's part: per reconstructed frame a hand state (and a hand marker), the whole-sequence
    messages once; its world -> object transforms as its run report says it sent them (the frames whose object
    pose is known), at most one per frame."""
    n = int(frames_reconstructed)
    out.add(T.HAND_STATE.name, n, "optimizer")
    if publish_markers:
        out.add(T.MARKERS.name, n + 1, "optimizer (hand per frame + object mesh)")
    for topic in (T.TF_STATIC, T.GRASP_EVENT, T.HAND_TRAJECTORY, T.RUN_REPORT):
        out.add(topic.name, 1, "optimizer")
    tf = (published or {}).get(T.TF.name)
    if tf is None:
        out.add(T.TF.name, 0, "optimizer (object poses)", n)
    else:
        out.add(T.TF.name, int(tf), "optimizer (object poses)")


__all__ = ["Expected", "RecordPlan", "add_optimizer", "perception_plan"]
