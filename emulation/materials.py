"""Surface materials of the emulated farm: visible albedo, 850 nm NIR reflectance, gloss, label id.

NIR reflectance of berries 0.7-0.8 follows the paper (after Liu et al.); leaves reflect strongly in NIR
(~0.5), black plastic weakly. gloss is the fraction of reflected light in a specular lobe (0 matte,
1 mirror-like) and shininess its Phong exponent: wet ripe berries and new plastic are the glossy ones.
texture is the natural 850 nm texture over the surface (emulation.texture): soil grain, leaf venation,
achenes on the fruit, the grain of sheet metal and plastic; scales and contrasts are modelling choices.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sensors.frame import BACKGROUND, FLOWER, GROW_BAG, LEAF, RIPE, STEM, TABLE, UNRIPE
from emulation.texture import NirTexture


@dataclass(frozen=True)
class Material:
    """One surface kind. albedo: visible RGB in [0, 1], sRGB-encoded (as a colour picker gives it);
    nir: 850 nm diffuse reflectance in [0, 1]; gloss: specular fraction in [0, 1]; shininess: Phong
    exponent of the gloss lobe; label: class id; texture: how the NIR reflectance varies over the
    surface."""

    name: str
    albedo: tuple[float, float, float]
    nir: float
    gloss: float
    shininess: float
    label: int
    texture: NirTexture = NirTexture()

    def linear_albedo(self) -> np.ndarray:
        """The visible albedo as linear reflectance, (3,) float32 RGB (the sRGB transfer undone)."""
        a = np.asarray(self.albedo, np.float32)
        return np.where(a <= 0.04045, a / 12.92, ((a + 0.055) / 1.055) ** 2.4).astype(np.float32)


# Natural 850 nm texture: achenes about 3 mm apart on the fruit, leaf veins at the scale of the
# secondary venation.
ACHENES = NirTexture("achenes", 0.003, 0.35)
VEINS = NirTexture("veins", 0.006, 0.12)

RIPE_BERRY = Material("ripe_berry", (0.72, 0.05, 0.06), 0.75, 0.35, 60.0, RIPE, ACHENES)
TURNING_BERRY = Material("turning_berry", (0.85, 0.55, 0.35), 0.75, 0.30, 50.0, UNRIPE, ACHENES)
UNRIPE_BERRY = Material("unripe_berry", (0.62, 0.78, 0.38), 0.72, 0.25, 40.0, UNRIPE, ACHENES)
LEAF_MAT = Material("leaf", (0.16, 0.38, 0.10), 0.50, 0.12, 20.0, LEAF, VEINS)
# Older, darker foliage: plants differ in shade, as in a real row.
OLD_LEAF = Material("old_leaf", (0.10, 0.27, 0.07), 0.48, 0.10, 20.0, LEAF, VEINS)
STEM_MAT = Material("stem", (0.30, 0.45, 0.18), 0.45, 0.05, 10.0, STEM, NirTexture("grain", 0.002, 0.05))
FLOWER_MAT = Material("flower", (0.95, 0.95, 0.90), 0.80, 0.05, 10.0, FLOWER, NirTexture("veins", 0.004, 0.05))
TABLE_MAT = Material("table", (0.55, 0.56, 0.58), 0.40, 0.20, 30.0, TABLE, NirTexture("grain", 0.0015, 0.10))
GROW_BAG_MAT = Material("grow_bag", (0.92, 0.92, 0.90), 0.85, 0.45, 80.0, GROW_BAG, NirTexture("grain", 0.010, 0.05))
GROUND_MAT = Material("ground", (0.30, 0.26, 0.20), 0.30, 0.0, 1.0, BACKGROUND, NirTexture("grain", 0.004, 0.30))
# Black plastic: woven ground cover under the table, and black grow bags (sheet film, no weave); weak in NIR.
BLACK_PLASTIC = Material("black_plastic", (0.05, 0.05, 0.06), 0.08, 0.30, 40.0, GROW_BAG,
                         NirTexture("weave", 0.003, 0.15))
BLACK_GROW_BAG = replace(BLACK_PLASTIC, name="black_grow_bag", texture=NirTexture("grain", 0.010, 0.05))
# Woven polypropylene ground cover over the polytunnel floor (white, to light the crop from below):
# bright in NIR, with the sheen of plastic and the tapes of its weave.
GROUND_COVER = Material("ground_cover", (0.82, 0.83, 0.80), 0.80, 0.25, 40.0, GROW_BAG,
                        NirTexture("weave", 0.003, 0.10))
# The polytunnel's diffusing sheet, seen far behind the table.
POLYTUNNEL = Material("polytunnel", (0.86, 0.88, 0.86), 0.60, 0.0, 1.0, BACKGROUND, NirTexture("grain", 0.020, 0.05))

# Test targets: a matte grey card and a polished sphere.
MATTE_GREY = Material("matte_grey", (0.5, 0.5, 0.5), 0.5, 0.0, 1.0, BACKGROUND)
GLOSSY = Material("glossy", (0.7, 0.05, 0.05), 0.75, 0.6, 80.0, RIPE)
