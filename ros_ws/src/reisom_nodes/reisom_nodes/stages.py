"""The perception stages of the graph as data: which node kind produces which topics from which inputs, and the
plan of an offline run (replay every stage whose outputs the input bag already has, compute the others)."""

from __future__ import annotations

from dataclasses import dataclass, field

from reisom_core import topics as T
from reisom_core.errors import InputError


@dataclass(frozen=True)
class Stage:
    kind: str  # graph.NODE_KINDS key
    outputs: tuple[T.Topic, ...]
    inputs: tuple[T.Topic, ...]  # needed to compute the outputs
    optional_inputs: tuple[T.Topic, ...] = ()


STAGES: dict[str, Stage] = {
    "mask": Stage("mask", (T.OBJECT_MASK,), (T.RGB, T.CAMERA_INFO, T.PROMPT), (T.DEPTH, T.PROMPT_MASK)),
    "scene": Stage("scene", (T.TF, T.SCENE_CLOUD), (T.RGB, T.DEPTH, T.CAMERA_INFO)),
    "object_model": Stage("object_model", (T.OBJECT_MODEL,), (T.RGB, T.DEPTH, T.CAMERA_INFO, T.OBJECT_MASK)),
    "object_pose": Stage("object_pose", (T.OBJECT_POSE,),
                         (T.RGB, T.DEPTH, T.CAMERA_INFO, T.OBJECT_MASK, T.OBJECT_MODEL)),
    "hand": Stage("hand", (T.HAND_ESTIMATES,), (T.RGB, T.CAMERA_INFO), (T.DEPTH,)),
}
PRODUCED_BY = {topic.name: stage for stage in STAGES.values() for topic in stage.outputs}

# What the optimizer needs (the scene cloud is optional).
OPTIMIZER_REQUIRED = (T.CAMERA_INFO, T.TF, T.OBJECT_MODEL, T.OBJECT_POSE, T.HAND_ESTIMATES)


@dataclass
class Plan:
    """Which stages run and which topics the player replays from the bag."""

    run: list[str] = field(default_factory=list)  # stage kinds to compute, in dependency order
    replayed: list[str] = field(default_factory=list)  # stage kinds whose outputs come from the bag
    player_topics: list[str] = field(default_factory=list)

    def describe(self) -> str:
        run = ", ".join(self.run) or "none"
        rep = ", ".join(self.replayed) or "none"
        return f"computed stages: {run}; replayed from the bag: {rep}"


def plan_offline(bag_topics: dict[str, int], required: tuple[T.Topic, ...] = OPTIMIZER_REQUIRED,
                 force: tuple[str, ...] = (), bag: str = "input bag") -> Plan:
    """The stages to compute so that every ``required`` topic exists, given ``bag_topics`` (name -> count).

    A stage whose outputs are all in the bag is replayed unless named in ``force``; a raw input (camera topics,
    prompt) missing from the bag is an InputError naming it and the stage that needs it."""
    for name in force:
        if name not in STAGES:
            raise InputError(f"unknown stage {name!r}; stages: {', '.join(STAGES)}")
    have = {t for t, n in bag_topics.items() if n > 0}
    run: list[str] = []

    def need(topic: T.Topic, why: str) -> None:
        stage = PRODUCED_BY.get(topic.name)
        if stage is None:
            if topic.name not in have:
                raise InputError(f"{bag} lacks {topic.name} ({topic.msgtype}), needed by {why}; topics present: "
                                 f"{', '.join(sorted(have)) or 'none'}")
            return
        if stage.kind in run:
            return
        if stage.kind not in force and all(o.name in have for o in stage.outputs):
            return
        for dep in stage.inputs:
            need(dep, f"the {stage.kind} stage")
        run.append(stage.kind)

    for topic in required:
        need(topic, "the optimizer")
    for kind in force:
        if kind not in run:
            for dep in STAGES[kind].inputs:
                need(dep, f"the {kind} stage")
            run.append(kind)
    computed = {o.name for k in run for o in STAGES[k].outputs}
    replayed = [k for k, s in STAGES.items() if k not in run and all(o.name in have for o in s.outputs)]
    player_topics = sorted(t for t in have if t not in computed)
    return Plan(run=run, replayed=replayed, player_topics=player_topics)
