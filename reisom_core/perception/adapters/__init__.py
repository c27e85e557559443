"""Foundation-model adapters (SAM2, SpatialTrackerV2, Hi3DGen/Amodal3R, FoundationPose, HaPTIC, EgoAllo); each
imports its upstream code lazily and raises ModelUnavailableError naming what to install where."""
