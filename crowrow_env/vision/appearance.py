"""The renderer's randomisable appearance (colours, lighting, soil texture) and its
choices: the backends and the default raster scale."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Appearance:
    """Randomisable appearance inputs of the renderer (RGB in 0..255).

    Attributes:
        soil_rgb: mean soil colour.
        soil_contrast: relative amplitude of the soil texture (0 = uniform).
        plant_rgb, weed_rgb: base colours of crop plants and weeds.
        sky_rgb: colour above the horizon.
        brightness: global gain applied to the final image.
        light_direction: direction TO the light (world).
        ambient, diffuse: TinyRenderer lighting coefficients for plants.
        texture_seed: seed of the soil texture.
        texture_res: soil texture resolution (m per texel).
    """

    soil_rgb: tuple[int, int, int] = (120, 92, 66)
    soil_contrast: float = 0.25
    plant_rgb: tuple[int, int, int] = (62, 140, 48)
    weed_rgb: tuple[int, int, int] = (110, 160, 60)
    sky_rgb: tuple[int, int, int] = (190, 205, 230)
    brightness: float = 1.0
    light_direction: tuple[float, float, float] = (0.4, 0.3, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.5
    texture_seed: int = 0
    texture_res: float = 0.01


#: Renderer backends: PyBullet's TinyRenderer (CPU, always there) or its EGL plugin.
BACKENDS = ("tiny", "egl")


def default_render_scale(width: int) -> float:
    """The default ``render_scale`` for an image ``width`` px wide: 0.5 above 400 px
    (640x480 is composed at 320x240), 0.75 above 100 px (160x120 at 120x90), else 1
    (tiny images keep every pixel)."""
    return 0.5 if width > 400 else 0.75 if width > 100 else 1.0
