"""The camera's photograph: what a real camera does to the rendered light before the file is written.

A recipe's ``[photo]`` table (``PhotoConfig``) gives each knob a seeded range; every view draws its
own values from ``seeds.photo_rng`` (its own stream: the pose, lighting and noise of the view are drawn
as before) and records them in its COCO image entry (``"photo"``). The defaults change nothing and
draw nothing, so the demo and paper recipes are exact as they were. Applied after the annotation,
which is of the scene (the boxes do not move: nothing here moves a pixel's content), in this order:

1. exposure: the linear light times 2^EV, EV in ``exposure_ev``;
2. white balance: red and blue gains in ``gain_red`` and ``gain_blue`` (green 1), as a camera that
   balanced for another colour temperature;
3. defocus: a Gaussian blur of sigma in ``defocus_px`` (pixels of the written image), with
   probability ``defocus_p``;
4. motion: a line blur of length in ``motion_px`` at a uniform angle, with probability ``motion_p``;
5. sensor noise: Gaussian of sigma in ``sensor_noise`` on [0, 1] (beside the scene's pixel noise);
6. JPEG: the file's quality drawn in ``jpeg_quality`` (jpg datasets; ``dataset.jpeg_quality`` when
   the range is empty).

Exposure and white balance act on linear light (sRGB decoded, scaled, encoded again), clipped at 1.
Ranges are ``[lo, hi]``, uniform; ``[x, x]`` is a fixed value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import RecipeError

__all__ = ["PhotoConfig", "sample_photo", "apply_photo"]

_RANGES = {"exposure_ev": (-3.0, 3.0), "gain_red": (0.25, 4.0), "gain_blue": (0.25, 4.0), "defocus_px": (0.0, 20.0),
           "motion_px": (0.0, 40.0), "sensor_noise": (0.0, 0.5), "jpeg_quality": (1, 100)}


@dataclass(frozen=True)
class PhotoConfig:
    """Seeded ranges of a camera's effects; the defaults are the identity (none of them)."""

    exposure_ev: tuple[float, float] = (0.0, 0.0)
    gain_red: tuple[float, float] = (1.0, 1.0)
    gain_blue: tuple[float, float] = (1.0, 1.0)
    defocus_p: float = 0.0
    defocus_px: tuple[float, float] = (0.0, 0.0)
    motion_p: float = 0.0
    motion_px: tuple[float, float] = (0.0, 0.0)
    sensor_noise: tuple[float, float] = (0.0, 0.0)
    jpeg_quality: tuple[int, int] = (0, 0)  # (0, 0): dataset.jpeg_quality

    def __post_init__(self):
        for name, (lo_ok, hi_ok) in _RANGES.items():
            v = getattr(self, name)
            try:
                lo, hi = (float(x) for x in v)
            except (TypeError, ValueError):
                raise RecipeError(f"photo.{name} must be a range [lo, hi], got {v!r}") from None
            if name == "jpeg_quality" and (lo, hi) == (0, 0):
                continue
            if not (math.isfinite(lo) and math.isfinite(hi) and lo_ok <= lo <= hi <= hi_ok):
                raise RecipeError(f"photo.{name} must be a range lo <= hi within [{lo_ok}, {hi_ok}], got {list(v)}")
            if name == "jpeg_quality" and not all(float(x).is_integer() for x in v):
                raise RecipeError(f"photo.jpeg_quality must be whole numbers, got {list(v)}")
        for name in _RANGES:  # one spelling of each range (a TOML [0, 1] and [0.0, 1.0] are the same recipe)
            kind = int if name == "jpeg_quality" else float
            object.__setattr__(self, name, tuple(kind(x) for x in getattr(self, name)))
        for name in ("defocus_p", "motion_p"):
            p = getattr(self, name)
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
                raise RecipeError(f"photo.{name} must be a probability in [0, 1], got {p!r}")

    @property
    def active(self) -> bool:
        return self != PhotoConfig()


def sample_photo(cfg: PhotoConfig, rng: np.random.Generator) -> dict:
    """One view's draw of every knob (a JSON-ready dict); nothing is drawn when ``cfg`` is the identity."""
    if not cfg.active:
        return {}

    def u(r):
        lo, hi = r
        return float(lo) if lo == hi else float(rng.uniform(lo, hi))

    out = {"exposure_ev": round(u(cfg.exposure_ev), 4), "gain_red": round(u(cfg.gain_red), 4),
           "gain_blue": round(u(cfg.gain_blue), 4)}
    defocus = rng.random() < cfg.defocus_p
    out["defocus_px"] = round(u(cfg.defocus_px), 3) if defocus else 0.0
    motion = rng.random() < cfg.motion_p
    out["motion_px"] = round(u(cfg.motion_px), 3) if motion else 0.0
    out["motion_deg"] = round(float(rng.uniform(0.0, 180.0)), 2) if motion else 0.0
    out["sensor_noise"] = round(u(cfg.sensor_noise), 5)
    out["jpeg_quality"] = int(round(u(cfg.jpeg_quality))) if tuple(cfg.jpeg_quality) != (0, 0) else 0
    out["noise_seed"] = int(rng.integers(0, 2 ** 31))
    return out


def _to_linear(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _to_srgb(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.clip(x, 0, None), 1 / 2.4) - 0.055)


def _colour(rgb: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """``rgb`` (uint8) as float32 in [0, 1] after exposure and white balance (``gains``, per channel, on
    linear light; none where every gain is 1). Each channel's result depends on its 8-bit value alone,
    so the formula runs on the 256 levels and the image looks its values up: the same float32 values
    as the formula on every pixel, 10x faster."""
    levels = np.arange(256, dtype=np.uint8).astype(np.float32) / 255.0
    if np.allclose(gains, 1.0):
        lut = np.repeat(levels[:, None], 3, 1)
    else:
        lut = np.clip(_to_srgb(np.clip(_to_linear(levels[:, None]) * gains, 0.0, 1.0)), 0.0, 1.0).astype(np.float32)
    out = np.empty(rgb.shape, np.float32)
    for c in range(3):
        out[..., c] = lut[:, c][rgb[..., c]]
    return out


def apply_photo(rgb: np.ndarray, p: dict) -> np.ndarray:
    """The photograph of ``rgb`` ((H, W, 3) uint8) under one view's draw ``p`` (``sample_photo``)."""
    if not p:
        return rgb
    import cv2

    gains = np.array([p["gain_red"], 1.0, p["gain_blue"]], np.float32) * np.float32(2.0 ** p["exposure_ev"])
    img = _colour(rgb, gains)
    if p["defocus_px"] > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=p["defocus_px"])
    if p["motion_px"] >= 1:
        n = int(math.ceil(p["motion_px"])) | 1
        k = np.zeros((n, n), np.float32)
        k[n // 2, :] = 1.0
        rot = cv2.getRotationMatrix2D((n / 2 - 0.5, n / 2 - 0.5), p["motion_deg"], 1.0)
        k = cv2.warpAffine(k, rot, (n, n))
        img = cv2.filter2D(img, -1, k / max(float(k.sum()), 1e-6), borderType=cv2.BORDER_REFLECT)
    if p["sensor_noise"] > 0:
        img += np.random.default_rng(p["noise_seed"]).normal(0.0, p["sensor_noise"], img.shape).astype(np.float32)
    np.clip(img, 0.0, 1.0, out=img)  # in place (img is this function's own): the same float32 values
    img *= 255.0
    img += 0.5
    return img.astype(np.uint8)
