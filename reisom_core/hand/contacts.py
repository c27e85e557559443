"""Contact-candidate vertex sets of the hand models: 115 vertices in 6 zones (palm and the five finger pads).

For MANO the set is the ObMan-derived one (``assets/mano_contact_zones_obman.json``: MANO vertex ids grouped by
zone, as distributed with the ObMan / hand-object-contact works and used by the paper's "115 contact candidates";
ids only, no MANO data). The open hand gets an equivalent set with the same zones and counts, chosen on its palmar
side when the asset is generated (``reisom_core.hand.open_hand``).
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
from jaxtyping import Int

# Zone index -> name; the keys "0".."5" of the ObMan JSON are these zones.
CONTACT_ZONE_NAMES: tuple[str, ...] = ("palm", "index", "middle", "ring", "pinky", "thumb")
# Number of candidates per zone (ObMan's MANO set); the open hand uses the same counts.
CONTACT_ZONE_COUNTS: tuple[int, ...] = (19, 28, 19, 7, 25, 17)
NUM_CONTACT_CANDIDATES = sum(CONTACT_ZONE_COUNTS)  # 115


def mano_contact_candidates() -> tuple[Int[np.ndarray, "115"], Int[np.ndarray, "115"]]:
    """MANO's 115 contact-candidate vertex ids and the zone index (into CONTACT_ZONE_NAMES) of each."""
    text = resources.files("reisom_core.hand").joinpath("assets/mano_contact_zones_obman.json").read_text()
    zones = json.loads(text)
    ids: list[int] = []
    zone_of: list[int] = []
    for z in range(len(CONTACT_ZONE_NAMES)):
        members = [int(v) for v in zones[str(z)]]
        ids.extend(members)
        zone_of.extend([z] * len(members))
    return np.asarray(ids, dtype=np.int64), np.asarray(zone_of, dtype=np.int64)
