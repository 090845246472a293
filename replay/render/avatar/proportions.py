"""Part names and the sizes of the reference figure (metres, for a figure
``REFERENCE_HEIGHT_M`` tall; scaled to the skeleton's rest height)."""

from __future__ import annotations

PART_NAMES = (
    "torso",
    "neck",
    "head",
    "upper_arm",
    "forearm",
    "hand",
    "thigh",
    "shin",
    "foot",
    "bone",
    "hair",
    "pelvis",
)
REFERENCE_HEIGHT_M = 1.75  # metres; the part sizes below are for a figure this tall
# Radii in metres for the reference figure: (start, middle, end) of each limb bone.
LIMB_RADII_M = {
    "thigh": (0.094, 0.082, 0.056),
    "shin": (0.054, 0.060, 0.036),
    "upper_arm": (0.050, 0.044, 0.037),
    "forearm": (0.038, 0.038, 0.027),
}
