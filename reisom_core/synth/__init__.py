"""Synthetic ground-truth world: YCB objects in a rendered scene, grasped and manipulated by the hand model, with
perception outputs simulated from documented error profiles."""

from reisom_core.synth.bag import GT_FILE, INPUT_BAG, write_synth_dir
from reisom_core.synth.objects import ObjectAsset, load_object, ycb_names
from reisom_core.synth.profiles import PRESETS, PerceptionProfile, Preset, preset
from reisom_core.synth.sequence import GroundTruth, SynthConfig, SynthSequence, generate_sequence, load_gt, save_gt

__all__ = ["GT_FILE", "INPUT_BAG", "PRESETS", "GroundTruth", "ObjectAsset", "PerceptionProfile", "Preset",
           "SynthConfig", "SynthSequence", "generate_sequence", "load_gt", "load_object", "preset", "save_gt",
           "write_synth_dir", "ycb_names"]
