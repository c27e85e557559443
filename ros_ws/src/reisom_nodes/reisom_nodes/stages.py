"""The perception stages of the graph as data: which node kind produces which topics from which inputs, and the
plan of an offline run (replay every stage whose outputs the input bag already has, compute the others).

Depth is a role: the stages that use depth take the sensor's (/camera/depth/image_raw) when the bag has it, else
the depth the scene stage estimates from RGB (/reisom/scene/depth, SpatialTrackerV2): ``stages_for("estimated")``
is the table of an RGB-only run (the scene stage then needs no depth and publishes it). ``stages_for("none")`` is
the CPU RGB-only default (static camera, given mesh): no stage takes depth at all."""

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
DEPTH_SOURCES = ("sensor", "estimated", "none")


def stages_for(depth_source: str) -> dict[str, Stage]:
    """The stage table when depth comes from the sensor (STAGES), is estimated by the scene stage, or is absent."""
    if depth_source == "sensor":
        return STAGES
    if depth_source not in DEPTH_SOURCES:
        raise InputError(f"depth source must be one of {DEPTH_SOURCES}, got {depth_source!r}")

    if depth_source == "none":
        def drop(topics: tuple[T.Topic, ...]) -> tuple[T.Topic, ...]:
            return tuple(t for t in topics if t != T.DEPTH)

        return {k: Stage(s.kind, s.outputs, drop(s.inputs), drop(s.optional_inputs)) for k, s in STAGES.items()}

    def swap(topics: tuple[T.Topic, ...]) -> tuple[T.Topic, ...]:
        return tuple(T.ESTIMATED_DEPTH if t == T.DEPTH else t for t in topics)

    out = {k: Stage(s.kind, s.outputs, swap(s.inputs), swap(s.optional_inputs)) for k, s in STAGES.items()}
    scene = STAGES["scene"]
    out["scene"] = Stage("scene", scene.outputs + (T.ESTIMATED_DEPTH,),
                         tuple(t for t in scene.inputs if t != T.DEPTH))
    return out


def depth_source_of(bag_topics: dict[str, int], estimates_depth: bool = True) -> str:
    """``sensor`` when the bag has sensor depth, else (RGB-only input) ``estimated`` when the scene backend
    estimates depth or the bag carries estimated depth already (a perception bag from a GPU machine), ``none``
    otherwise (the CPU RGB-only default)."""
    if bag_topics.get(T.DEPTH.name, 0) > 0:
        return "sensor"
    return "estimated" if estimates_depth or bag_topics.get(T.ESTIMATED_DEPTH.name, 0) > 0 else "none"

# What the optimizer needs (the scene cloud is optional).
OPTIMIZER_REQUIRED = (T.CAMERA_INFO, T.TF, T.OBJECT_MODEL, T.OBJECT_POSE, T.HAND_ESTIMATES)


@dataclass
class Plan:
    """Which stages run and which topics the player replays from the bag."""

    run: list[str] = field(default_factory=list)  # stage kinds to compute, in dependency order
    replayed: list[str] = field(default_factory=list)  # stage kinds whose outputs come from the bag
    player_topics: list[str] = field(default_factory=list)
    depth_source: str = "sensor"  # where the stages' depth comes from (see stages_for)

    def describe(self) -> str:
        run = ", ".join(self.run) or "none"
        rep = ", ".join(self.replayed) or "none"
        return f"computed stages: {run}; replayed from the bag: {rep}"


def _replayable(stage: Stage, have: set[str], topic: T.Topic | None) -> bool:
    """All of the stage's outputs are in the bag; the scene's estimated depth counts only when it is the topic
    needed (a bag with camera poses but no estimated depth still replays the scene for the optimizer)."""
    return all(o.name in have for o in stage.outputs if o != T.ESTIMATED_DEPTH or o == topic)


def plan_offline(bag_topics: dict[str, int], required: tuple[T.Topic, ...] = OPTIMIZER_REQUIRED,
                 force: tuple[str, ...] = (), bag: str = "input bag", estimates_depth: bool = True) -> Plan:
    """The stages to compute so that every ``required`` topic exists, given ``bag_topics`` (name -> count).

    A stage whose outputs are all in the bag is replayed unless named in ``force``; a raw input (camera topics,
    prompt) missing from the bag is an InputError naming it and the stage that needs it. Without sensor depth
    the table of ``stages_for("estimated")`` is used (``estimates_depth``: the scene backend estimates depth),
    else that of ``stages_for("none")``."""
    depth_source = depth_source_of(bag_topics, estimates_depth)
    table = stages_for(depth_source)
    produced_by = {topic.name: stage for stage in table.values() for topic in stage.outputs}
    for name in force:
        if name not in STAGES:
            raise InputError(f"unknown stage {name!r}; stages: {', '.join(STAGES)}")
    have = {t for t, n in bag_topics.items() if n > 0}
    run: list[str] = []

    def need(topic: T.Topic, why: str) -> None:
        stage = produced_by.get(topic.name)
        if stage is None:
            if topic.name not in have:
                raise InputError(f"{bag} lacks {topic.name} ({topic.msgtype}), needed by {why}; topics present: "
                                 f"{', '.join(sorted(have)) or 'none'}")
            return
        if stage.kind in run:
            return
        if stage.kind not in force and _replayable(stage, have, topic):
            return
        for dep in stage.inputs:
            need(dep, f"the {stage.kind} stage")
        run.append(stage.kind)

    for topic in required:
        need(topic, "the optimizer")
    for kind in force:
        if kind not in run:
            for dep in table[kind].inputs:
                need(dep, f"the {kind} stage")
            run.append(kind)
    computed = {o.name for k in run for o in table[k].outputs}
    replayed = [k for k, s in table.items() if k not in run and _replayable(s, have, None)]
    player_topics = sorted(t for t in have if t not in computed)
    return Plan(run=run, replayed=replayed, player_topics=player_topics, depth_source=depth_source)
