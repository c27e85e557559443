"""The mask node: follows the prompted object through the video with the configured MaskTracker (SAM2 or the CPU
box tracker + depth band) and publishes one mono8 mask per frame it processes (empty before the prompt and when
lost). The tracker starts on the first processed frame at or after the prompt's stamp; live, when that is not the
prompt's own frame (the stage skipped it), the prompt is first moved there with optical flow from its frame.

With ``use_hands`` the hands' pixels are left out of the mask (a hand holding the object must not be fused into
its mesh). Offline the hand stage's estimate of the same frame is synchronized with the image; live the mask does
not wait for the hand stage: it uses the hands of the hand stage's frame nearest to its own (at most
``hands_max_age_s`` apart; none when there is no such frame)."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from reisom_core import topics as T
from reisom_core.io import convert

from reisom_nodes.node_base import main_for
from reisom_nodes.perception_base import PerceptionNode


class MaskNode(PerceptionNode):
    stage = "mask"
    INPUTS = (T.RGB, T.DEPTH, T.ESTIMATED_DEPTH, T.CAMERA_INFO, T.PROMPT, T.PROMPT_MASK, T.HAND_ESTIMATES,
              T.END_OF_SEQUENCE)
    OUTPUTS = (T.OBJECT_MASK,)

    def __init__(self, *, context=None, parameters=None, node_name: str = "reisom_mask") -> None:
        super().__init__(node_name, context=context, parameters=parameters)
        self._hands_lock = threading.Lock()
        use_depth = bool(self.declare("use_depth", True, "synchronize the depth (depth_source) with the images"))
        self.use_hands = bool(self.declare("use_hands", True, f"synchronize {T.HAND_ESTIMATES.name} with the "
                                                               "images and leave the hands' pixels out of the mask"))
        self.hands_max_age_s = float(self.declare(
            "hands_max_age_s", 0.2, f"live, use_hands: the hands of the {T.HAND_ESTIMATES.name} frame nearest to "
            "the image are left out, at most this far apart in time (s); the mask does not wait for the hand stage"))
        self.tracker = self.build_backend("mask")
        self.prompt = None  # (stamp_ns of its frame, or None: the next frame; perception ObjectPrompt)
        self.started = False
        self.pub = self.raw_publisher(T.OBJECT_MASK)
        self.prompt_masks: dict[int, np.ndarray] = {}  # stamp -> mask prompt (/reisom/prompt/mask)
        self.msg_subscription(T.PROMPT, self._on_prompt)
        self.msg_subscription(T.PROMPT_MASK, self._on_prompt_mask)
        from reisom_msgs.srv import SetObjectPrompts

        self.create_service(SetObjectPrompts, "~/set_prompts", self._on_set_prompts)
        topics = [T.RGB, T.CAMERA_INFO] + ([self.depth_input] if use_depth else []) + \
            ([T.HAND_ESTIMATES] if self.use_hands and self.offline else [])
        self._recent_hands: dict[int, bytes] = {}  # live: the hand stage's latest frames, stamp -> raw estimates
        self.hands_used = 0  # live: frames whose mask left out hands from a nearby hand-stage frame
        if self.use_hands and not self.offline:
            self.raw_subscription(T.HAND_ESTIMATES, self._on_hands)
        self.sync = self.frame_sync(topics, self._on_frame, "mask tracking", history=(T.RGB.name,))

    def _on_hands(self, raw: bytes) -> None:
        from reisom_nodes.recorder import header_stamp_ns

        raw = bytes(raw)
        stamp = header_stamp_ns(raw, T.HAND_ESTIMATES.msgtype)
        if stamp is None:
            return
        with self._hands_lock:
            self._recent_hands[stamp] = raw
            while len(self._recent_hands) > 32:
                del self._recent_hands[min(self._recent_hands)]

    def _nearest_hands(self, stamp_ns: int) -> Any | None:
        """Live: the hand stage's estimates of the frame nearest to ``stamp_ns`` within hands_max_age_s, or None."""
        from reisom_core.io.cdr import deserialize

        with self._hands_lock:
            if not self._recent_hands:
                return None
            near = min(self._recent_hands, key=lambda s: abs(s - stamp_ns))
            raw = self._recent_hands[near]
        if abs(near - stamp_ns) > self.hands_max_age_s * 1e9:
            return None
        return deserialize(raw, T.HAND_ESTIMATES.msgtype, where=f"topic {T.HAND_ESTIMATES.name}")

    def _to_prompt(self, data: convert.PromptData):
        from reisom_core.perception import ObjectPrompt

        return ObjectPrompt(box_xyxy=data.box, points_uv=data.points if len(data.points) else None,
                            point_labels=data.labels if len(data.labels) else None, object_id=data.object_id)

    def _on_prompt(self, msg: Any) -> None:
        data = convert.msg_to_prompt(msg, T.PROMPT.name)
        key = (data.stamp_ns, data.object_id, repr(data.box), repr(data.points))
        if key == getattr(self, "_prompt_key", None):
            return  # the same prompt again (a latched topic re-sent): keep tracking
        self._prompt_key = key
        self.prompt = (data.stamp_ns, self._to_prompt(data))
        self.started = False
        self.get_logger().info(f"prompt for {data.object_id} on the frame at {data.stamp_ns} ns")

    def _on_prompt_mask(self, msg: Any) -> None:
        self.prompt_masks[convert.header_stamp_ns(msg)] = convert.msg_to_mask(msg, T.PROMPT_MASK.name)

    def _on_set_prompts(self, request: Any, response: Any) -> Any:
        if not request.prompts:
            response.success, response.message = False, "no prompt given"
            return response
        try:
            data = convert.msg_to_prompt(request.prompts[0], "~/set_prompts")
            self.prompt = (None, self._to_prompt(data))  # applies from the next frame on
            self.started = False
            response.success, response.message = True, f"tracking {data.object_id} from the next frame"
        except Exception as exc:  # a bad prompt is the caller's error, not the node's
            response.success, response.message = False, str(exc)
        return response

    def _prompt_on(self, frame, stamp_ns: int):
        """The prompt for ``frame``: as given when the frame is the prompt's (or the prompt has no frame), else
        moved from the prompt's frame by optical flow (live: that frame was skipped)."""
        prompt_stamp, prompt = self.prompt
        mask = self.prompt_masks.get(prompt_stamp) if prompt_stamp is not None else None
        if mask is not None and prompt.mask is None:  # the mask prompt of that frame (/reisom/prompt/mask)
            import dataclasses

            prompt = dataclasses.replace(prompt, mask=mask)
        if prompt_stamp is None or prompt_stamp == stamp_ns or self.offline:
            return prompt
        from reisom_nodes.perception_base import LatestFrameSync

        source = self.sync.recent(T.RGB.name, prompt_stamp) if isinstance(self.sync, LatestFrameSync) else None
        if source is None:
            self.get_logger().warning(f"the prompt's frame ({prompt_stamp} ns) is no longer kept: starting from the "
                                      f"prompt as given on the frame at {stamp_ns} ns")
            return prompt
        from reisom_core.perception.prompt_flow import move_prompt

        moved = move_prompt(prompt, convert.msg_to_rgb(source, T.RGB.name), frame.rgb,
                            where=f" (prompt frame {prompt_stamp} ns -> processed frame {stamp_ns} ns)")
        self.get_logger().info(f"prompt frame {prompt_stamp} ns was skipped: prompt moved by optical flow to the "
                               f"frame at {stamp_ns} ns (box {np.round(moved.bbox(), 1).tolist()})")
        return moved

    def _on_frame(self, stamp_ns: int, parts: dict[str, Any]) -> None:
        from reisom_core.perception.driver import exclude_hand, hand_exclusion_mask

        frame = self.frame_of(stamp_ns, parts)
        hand_px = None
        hands_msg = parts.get(T.HAND_ESTIMATES.name)
        if hands_msg is None and self.use_hands and not self.offline:
            hands_msg = self._nearest_hands(stamp_ns)
        if hands_msg is not None:
            hands = [h for h in convert.msg_to_hand_estimates(hands_msg, T.HAND_ESTIMATES.name)
                     if h.valid and h.keypoints_2d is not None]
            hand_px = hand_exclusion_mask(hands, frame.rgb.shape[:2]) if hands else None
            self.hands_used += hand_px is not None and T.HAND_ESTIMATES.name not in parts
        if self.prompt is not None and not self.started and (self.prompt[0] is None or stamp_ns >= self.prompt[0]):
            estimate = exclude_hand(self.tracker.reset(frame, self._prompt_on(frame, stamp_ns)), hand_px)
            self.started = True
        elif self.started:
            estimate = exclude_hand(self.tracker.update(frame, exclude_mask=hand_px), hand_px)
        else:
            estimate = None
        mask = estimate.mask if estimate is not None and not estimate.lost else np.zeros(frame.rgb.shape[:2], bool)
        self.pub.publish_msg(convert.mask_to_msg(mask, stamp_ns, T.FRAME_CAMERA))


main = main_for(MaskNode)

if __name__ == "__main__":
    main()
