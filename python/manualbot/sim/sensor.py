"""Kinect-like sensor noise for rendered RGB-D frames (world side: the simulated camera)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseModel:
    """Kinect-like sensor noise.

    Depth: Gaussian with sigma = ``depth_sigma_coeff`` * z^2 [m] (Khoshelham & Elberink 2012),
    quantised to ``depth_quantum``, random dropouts, dropouts along depth discontinuities; colour:
    Gaussian pixel noise of ``rgb_sigma`` grey levels.
    """

    depth_sigma_coeff: float = 2.85e-3
    depth_quantum: float = 0.001
    dropout_rate: float = 0.01
    edge_jump: float = 0.03
    edge_dropout: float = 0.5
    rgb_sigma: float = 4.0

    def apply(self, rgb: np.ndarray, depth_m: np.ndarray, rng: np.random.Generator,
              pool: _NoisePool | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Noisy (uint8 RGB, uint16 depth [mm]) from a clean render (depth in metres, 0 = none).

        ``pool`` (pre-drawn standard-normal fields, shifted at random per frame) makes a frame's
        noise ~5x cheaper than fresh draws; without it fresh noise is drawn.
        """
        h, w = depth_m.shape
        z = depth_m.astype(np.float32)
        gz, gc = pool.draw(h, w, rng) if pool is not None else (
            rng.standard_normal(z.shape, dtype=np.float32), rng.standard_normal(rgb.shape, dtype=np.float32))
        noisy = z + gz * (np.float32(self.depth_sigma_coeff) * z * z)
        q = np.float32(self.depth_quantum)
        noisy = np.round(noisy / q) * q
        drop = rng.random(z.shape, dtype=np.float32) < self.dropout_rate
        if self.edge_dropout > 0:
            jump = np.zeros(z.shape, bool)
            dz_x = np.abs(np.diff(z, axis=1)) > self.edge_jump
            dz_y = np.abs(np.diff(z, axis=0)) > self.edge_jump
            jump[:, 1:] |= dz_x
            jump[:, :-1] |= dz_x
            jump[1:, :] |= dz_y
            jump[:-1, :] |= dz_y
            drop |= jump & (rng.random(z.shape, dtype=np.float32) < self.edge_dropout)
        noisy[drop | (z <= 0)] = 0.0
        depth_mm = np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16)
        col = rgb.astype(np.float32) + gc * np.float32(self.rgb_sigma)
        return np.clip(np.round(col), 0, 255).astype(np.uint8), depth_mm


class _NoisePool:
    """Standard-normal fields drawn once; each frame takes a randomly shifted window."""

    PAD = 96

    def __init__(self, h: int, w: int, rng: np.random.Generator) -> None:
        self.depth = rng.standard_normal((h + self.PAD, w + self.PAD), dtype=np.float32)
        self.rgb = rng.standard_normal((h + self.PAD, w + self.PAD, 3), dtype=np.float32)

    def draw(self, h: int, w: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        a, b, c, d = rng.integers(0, self.PAD, 4)
        return self.depth[a:a + h, b:b + w], self.rgb[c:c + h, d:d + w]


__all__ = ["NoiseModel"]
