"""Glove tracker: RGB-D frames -> 3-D centres of the red (thumb T), blue (index I) and yellow
(between them, B) glove markers -> :class:`HandTrajectory`.

Per frame (all pixel work in OpenCV, candidate logic vectorised in numpy)::

    region of interest around the previous detection (whole frame when lost)
    -> RGB to HSV -> per-marker HSV threshold (two hue bands for red)
    -> AND depth foreground mask (closer than the static background by a margin)
    -> opening (erode, dilate) -> connected components with moments (area, centroid)
    -> up to ``max_candidates`` blobs per marker -> robust depth (median over the blob)
    -> sphere-centre correction -> deprojection with the intrinsics
    -> geometric consistency (plausible |BI|, |BT|, |IT|) + gating from the previous frame
    -> camera -> robot transform (4x4)

and over the whole demonstration: a background depth model, short gaps interpolated, long gaps
reported (frames marked invalid, never dropped), moving-average or Savitzky-Golay smoothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from itertools import product

import cv2
import numpy as np

from manualbot import limits
from manualbot.errors import InvalidDemonstration, InvalidInput, InvalidParameter
from manualbot.tracking.hand import HandTrajectory, runs, smooth
from manualbot.tracking.recording import Demonstration, Intrinsics

MARKERS = ("B", "I", "T")


@dataclass(frozen=True)
class ColorRange:
    """HSV bands of one marker colour (OpenCV scale: H 0-179, S and V 0-255).

    ``bands`` is a tuple of (lo, hi) triples; red needs two bands around the hue wrap.
    """

    bands: tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]

    def __post_init__(self) -> None:
        if not self.bands:
            raise InvalidParameter("a colour range needs at least one HSV band")
        for lo, hi in self.bands:
            if len(lo) != 3 or len(hi) != 3 or any(a > b for a, b in zip(lo, hi, strict=True)):
                raise InvalidParameter(f"bad HSV band {lo}..{hi}")

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """uint8 mask (255 inside) of the pixels of ``hsv`` within the bands."""
        lo, hi = self.bands[0]
        m = cv2.inRange(hsv, lo, hi)
        for lo, hi in self.bands[1:]:
            m = cv2.bitwise_or(m, cv2.inRange(hsv, lo, hi))
        return m


def default_colors() -> dict[str, ColorRange]:
    """The thesis's glove: red thumb T, blue index finger I, yellow B between them."""
    return {
        "T": ColorRange((((0, 130, 60), (8, 255, 255)), ((172, 130, 60), (179, 255, 255)))),
        "I": ColorRange((((105, 130, 50), (128, 255, 255)),)),
        "B": ColorRange((((22, 130, 80), (34, 255, 255)),)),
    }


@dataclass(frozen=True)
class TrackerConfig:
    """Tracker parameters (lengths in metres, areas in pixels)."""

    marker_radius: float = 0.012  # sphere radius of a marker; 0 for flat colour patches
    min_area: int = 10  # smallest blob kept [px]
    open_kernel: int = 3  # opening structuring element size [px] (0 = no opening)
    foreground_margin: float = 0.02  # closer than the background by this much = foreground
    depth_min: float = 0.3  # working range of the sensor
    depth_max: float = 4.0
    max_candidates: int = 3  # blobs per marker handed to the geometric check
    bi_range: tuple[float, float] = (0.02, 0.16)  # plausible |BI|
    bt_range: tuple[float, float] = (0.02, 0.16)  # plausible |BT|
    it_range: tuple[float, float] = (0.0, 0.17)  # plausible |IT| (fingers may touch)
    gate: float = 0.06  # largest marker jump from the previous frame [m]
    gate_growth: float = 0.03  # gate growth per lost frame [m]
    roi_margin: float = 0.12  # region of interest around the previous detection [m]
    background_frames: int = 60  # frames sampled for the background depth model
    max_gap: int = 5  # gaps up to this many frames are interpolated
    smoothing: str = "moving-average"  # or "savgol" or "none"
    smoothing_window: int = 5
    smoothing_polyorder: int = 2

    def __post_init__(self) -> None:
        if self.marker_radius < 0 or self.foreground_margin < 0 or self.gate <= 0:
            raise InvalidParameter("marker_radius, foreground_margin must be >= 0 and gate > 0")
        if not 0 < self.depth_min < self.depth_max:
            raise InvalidParameter(f"need 0 < depth_min < depth_max, got {self.depth_min}, {self.depth_max}")
        if self.min_area < 1 or self.max_candidates < 1 or self.max_gap < 0:
            raise InvalidParameter("min_area, max_candidates must be >= 1 and max_gap >= 0")
        if self.smoothing not in ("moving-average", "savgol", "none"):
            raise InvalidParameter(f"smoothing must be moving-average, savgol or none, got {self.smoothing!r}")


@dataclass
class Markers:
    """One frame's marker centres [m] in the robot frame (None when not found) and their pixels."""

    B: np.ndarray | None = None
    I: np.ndarray | None = None  # noqa: E741
    T: np.ndarray | None = None
    pixels: dict[str, tuple[float, float]] = field(default_factory=dict)
    camera: dict[str, np.ndarray] = field(default_factory=dict)  # centres in the camera frame [m]

    @property
    def found(self) -> bool:
        return self.B is not None and self.I is not None and self.T is not None


class GloveTracker:
    """Track the three-marker glove in RGB-D frames.

    Args:
        intrinsics: camera intrinsics of the (registered) colour and depth images.
        T_robot_camera: 4x4 camera -> robot transform (identity: results in the camera frame).
        colors: HSV ranges per marker name ``B``, ``I``, ``T`` (default: :func:`default_colors`).
        config: :class:`TrackerConfig`.
    """

    def __init__(self, intrinsics: Intrinsics, T_robot_camera: np.ndarray | None = None,
                 colors: dict[str, ColorRange] | None = None, config: TrackerConfig | None = None) -> None:
        self.intrinsics = intrinsics
        T = np.eye(4) if T_robot_camera is None else np.asarray(T_robot_camera, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InvalidInput("T_robot_camera must be a finite 4x4 matrix")
        self.T_robot_camera = T
        self.colors = default_colors() if colors is None else dict(colors)
        missing = set(MARKERS) - set(self.colors)
        if missing:
            raise InvalidParameter(f"colors lacks markers {sorted(missing)}")
        self.config = config or TrackerConfig()
        k = self.config.open_kernel
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else None
        h, w = intrinsics.height, intrinsics.width
        # per-pixel unit-plane coordinates ((u - cx) / fx, (v - cy) / fy) for deprojection
        self._xs = (np.arange(w) - intrinsics.cx) / intrinsics.fx
        self._ys = (np.arange(h) - intrinsics.cy) / intrinsics.fy

    # ------------------------------------------------------------------ calibration
    def calibrate(self, rgb: np.ndarray, regions: dict[str, np.ndarray | tuple[int, int, int, int]],
                  hue_margin: int = 4, sat_margin: int = 30, val_margin: int = 30) -> dict[str, ColorRange]:
        """Learn the HSV thresholds of markers from one frame and regions marked on it.

        ``regions`` maps a marker name to a boolean mask (H, W) or a box (x, y, w, h) covering
        that marker's pixels. Hue bands are the 2nd-98th percentile (circular, so red works)
        widened by ``hue_margin``; S and V lower bounds the 2nd percentile minus the margins.
        Returns and installs the new ranges.
        """
        rgb = self._check_rgb(rgb)
        if not isinstance(regions, dict):
            raise InvalidInput(f"regions must map marker names to masks or boxes, got {type(regions).__name__}")
        hue_margin = limits.integer("hue_margin", hue_margin, 0, 90)
        sat_margin = limits.integer("sat_margin", sat_margin, 0, 255)
        val_margin = limits.integer("val_margin", val_margin, 0, 255)
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
        height, width = rgb.shape[:2]
        for name, region in regions.items():
            if name not in MARKERS:
                raise InvalidInput(f"unknown marker {name!r} (B, I, T)")
            if isinstance(region, tuple):
                if len(region) != 4:
                    raise InvalidInput(f"box for marker {name} must be (x, y, w, h), got {region!r}")
                x, y, w, h = (limits.integer(f"box {k} of marker {name}", v, -limits.MAX_SIZE) for k, v in zip("xywh", region, strict=True))
                # the part of the box inside the frame (a box outside it selects nothing)
                x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + max(w, 0), width), min(y + max(h, 0), height)
                if x0 >= x1 or y0 >= y1:
                    raise InvalidInput(f"box {region!r} of marker {name} lies outside the {width}x{height} frame")
                mask = np.zeros(rgb.shape[:2], bool)
                mask[y0:y1, x0:x1] = True
            else:
                mask = limits.array(f"region mask for {name}", region, np.bool_)
                if mask.shape != rgb.shape[:2]:
                    raise InvalidInput(f"region mask for {name} has shape {mask.shape}, frame {rgb.shape[:2]}")
            px = hsv[mask]
            if px.shape[0] < 5:
                raise InvalidInput(f"region for marker {name} covers {px.shape[0]} pixels (need >= 5)")
            # circular hue statistics: rotate so the mean hue sits at 90, then take percentiles
            ang = px[:, 0].astype(float) * (2 * np.pi / 180)
            mean = np.angle(np.mean(np.exp(1j * ang))) * 180 / (2 * np.pi)
            shift = int(round(90 - mean)) % 180
            hs = (px[:, 0].astype(int) + shift) % 180
            lo_h = int(np.percentile(hs, 2)) - hue_margin - shift
            hi_h = int(np.percentile(hs, 98)) + hue_margin - shift
            s_lo = max(int(np.percentile(px[:, 1], 2)) - sat_margin, 0)
            v_lo = max(int(np.percentile(px[:, 2], 2)) - val_margin, 0)
            bands = []
            for a, b in ((lo_h, hi_h), (lo_h + 180, hi_h + 180), (lo_h - 180, hi_h - 180)):
                a, b = max(a, 0), min(b, 179)
                if a <= b:
                    bands.append(((a, s_lo, v_lo), (b, 255, 255)))
            self.colors[name] = ColorRange(tuple(bands))
        return self.colors

    # ------------------------------------------------------------------ one frame
    def track_frame(self, rgb: np.ndarray, depth: np.ndarray, background: np.ndarray | None = None,
                    prior: Markers | None = None, frames_since_prior: int = 1) -> Markers:
        """Find the markers in one frame.

        Args:
            rgb: (H, W, 3) uint8 RGB image.
            depth: (H, W) uint16 depth [mm] aligned with ``rgb`` (0 = no reading).
            background: optional (H, W) uint16 background depth [mm] (see :meth:`background_model`);
                without it, every pixel inside the sensor's working range counts as foreground.
            prior: the previous frame's detection, for the region of interest and gating.
            frames_since_prior: how many frames ago ``prior`` was measured.
        """
        rgb = self._check_rgb(rgb)
        depth = self._check_depth(depth)
        cfg = self.config
        x0, y0, x1, y1 = self._roi(prior)
        crop = rgb[y0:y1, x0:x1]
        dcrop = depth[y0:y1, x0:x1]
        hsv = cv2.cvtColor(crop, cv2.COLOR_RGB2HSV)
        # foreground: in the working range and closer than the background (dropouts stay possible)
        lo, hi = int(cfg.depth_min * 1000), int(cfg.depth_max * 1000)
        fg = cv2.inRange(dcrop, lo, hi)
        if background is not None:
            bg = background[y0:y1, x0:x1]
            near = cv2.compare(dcrop, cv2.subtract(bg, int(round(cfg.foreground_margin * 1000))), cv2.CMP_LT)
            fg = cv2.bitwise_and(fg, cv2.bitwise_or(near, cv2.inRange(bg, 0, 0)))
        fg = cv2.bitwise_or(fg, cv2.inRange(dcrop, 0, 0))
        cands: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for name in MARKERS:
            mask = cv2.bitwise_and(self.colors[name].mask(hsv), fg)
            if self._kernel is not None:
                mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
            cands[name] = self._candidates(mask, dcrop, x0, y0)
        return self._choose(cands, prior, frames_since_prior)

    def _roi(self, prior: Markers | None) -> tuple[int, int, int, int]:
        w, h = self.intrinsics.width, self.intrinsics.height
        if prior is None or not prior.found or len(prior.pixels) < 3 or len(prior.camera) < 3:
            return 0, 0, w, h
        uv = np.array([prior.pixels[m] for m in MARKERS])
        z = max(min(float(prior.camera[m][2]) for m in MARKERS), self.config.depth_min)
        pad = self.config.roi_margin * self.intrinsics.fx / z
        x0, y0 = np.floor(uv.min(axis=0) - pad).astype(int)
        x1, y1 = np.ceil(uv.max(axis=0) + pad).astype(int)
        return max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)

    def _candidates(self, mask: np.ndarray, depth: np.ndarray, x0: int, y0: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Blobs of ``mask`` -> (K, 3) camera-frame centres [m], (K, 2) pixels, (K,) areas."""
        cfg = self.config
        bx, by, bw, bh = cv2.boundingRect(mask)  # labelling only where the mask has pixels
        if bw == 0 or bh == 0:
            return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)
        mask, depth = mask[by:by + bh, bx:bx + bw], depth[by:by + bh, bx:bx + bw]
        x0, y0 = x0 + bx, y0 + by
        n, labels, stats, cents = cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, cv2.CV_32S, cv2.CCL_GRANA)
        areas = stats[1:, cv2.CC_STAT_AREA]
        order = np.argsort(-areas)[: cfg.max_candidates]
        order = order[areas[order] >= cfg.min_area]
        pts, pix, ars = [], [], []
        for k in order + 1:
            x, y, w, h = stats[k, :4]
            sub = labels[y:y + h, x:x + w] == k
            d = depth[y:y + h, x:x + w][sub]
            d = d[d > 0]
            if d.size < 3:
                continue
            z_med = float(np.median(d)) * 1e-3
            u, v = cents[k, 0] + x0, cents[k, 1] + y0
            ray = np.array([(u - self.intrinsics.cx) / self.intrinsics.fx,
                            (v - self.intrinsics.cy) / self.intrinsics.fy, 1.0])
            ray /= np.linalg.norm(ray)
            # median visible-surface depth of a sphere -> its centre: half of the blob's area lies
            # within radius rho_med of the ray through the centre, where the surface sits
            # sqrt(r^2 - rho_med^2) in front of the centre.
            r = cfg.marker_radius
            rho_med = np.sqrt(stats[k, cv2.CC_STAT_AREA] / (2 * np.pi)) * z_med / self.intrinsics.fx
            offset = np.sqrt(max(r * r - rho_med * rho_med, 0.0))
            dist = z_med / ray[2] + offset
            pts.append(ray * dist)
            pix.append((u, v))
            ars.append(stats[k, cv2.CC_STAT_AREA])
        if not pts:
            return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0)
        return np.array(pts), np.array(pix), np.array(ars, float)

    def _choose(self, cands: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                prior: Markers | None, frames_since_prior: int) -> Markers:
        """Pick the (B, I, T) blob triple with plausible distances closest to the prior."""
        cfg = self.config
        counts = [cands[m][0].shape[0] for m in MARKERS]
        if min(counts) == 0:
            return Markers()
        combos = np.array(list(product(*(range(c) for c in counts))))
        P = {m: cands[m][0][combos[:, j]] for j, m in enumerate(MARKERS)}
        bi = np.linalg.norm(P["B"] - P["I"], axis=1)
        bt = np.linalg.norm(P["B"] - P["T"], axis=1)
        it = np.linalg.norm(P["I"] - P["T"], axis=1)
        ok = ((bi >= cfg.bi_range[0]) & (bi <= cfg.bi_range[1]) & (bt >= cfg.bt_range[0])
              & (bt <= cfg.bt_range[1]) & (it >= cfg.it_range[0]) & (it <= cfg.it_range[1]))
        # prefer big blobs (markers are the largest matching blobs near the hand)
        cost = -sum(np.log(cands[m][2][combos[:, j]]) for j, m in enumerate(MARKERS)) * 1e-3
        if prior is not None and prior.found and all(m in prior.camera for m in MARKERS):
            gate = cfg.gate + cfg.gate_growth * max(frames_since_prior - 1, 0)
            jump = np.stack([np.linalg.norm(P[m] - prior.camera[m], axis=1) for m in MARKERS], axis=1)
            ok &= np.all(jump <= gate, axis=1)
            cost = cost + jump.sum(axis=1)
        if not np.any(ok):
            return Markers()
        best = int(np.argmin(np.where(ok, cost, np.inf)))
        R, t = self.T_robot_camera[:3, :3], self.T_robot_camera[:3, 3]
        out = Markers()
        for j, m in enumerate(MARKERS):
            pc = P[m][best]
            setattr(out, m, R @ pc + t)
            out.camera[m] = pc
            out.pixels[m] = tuple(cands[m][1][combos[best, j]])
        return out

    # ------------------------------------------------------------------ a whole demonstration
    def background_model(self, depth: np.ndarray) -> np.ndarray:
        """Static-scene depth [mm] from (N, H, W) frames: the per-pixel farthest reading over up to
        ``background_frames`` evenly spaced frames (the hand is only ever in front of the scene)."""
        depth = np.asarray(depth)
        if depth.ndim != 3:
            raise InvalidInput(f"depth frames must be (N, H, W), got {depth.shape}")
        idx = np.unique(np.linspace(0, depth.shape[0] - 1, min(self.config.background_frames,
                                                                 depth.shape[0])).astype(int))
        return np.max(depth[idx], axis=0)

    def track(self, demo: Demonstration, use_background: bool = True, *,
              progress: Callable[[int, int], None] | None = None) -> HandTrajectory:
        """Track every frame of ``demo``; lost frames stay in the result with ``valid`` False.
        ``progress(done, total)`` is called after each frame."""
        if not isinstance(demo, Demonstration):
            raise InvalidInput("track() needs a manualbot.tracking.Demonstration")
        demo.validate()
        if (demo.intrinsics.width, demo.intrinsics.height) != (self.intrinsics.width, self.intrinsics.height):
            raise InvalidDemonstration(
                f"demonstration frames are {demo.intrinsics.width}x{demo.intrinsics.height}, "
                f"tracker intrinsics {self.intrinsics.width}x{self.intrinsics.height}")
        n = len(demo)
        bg = self.background_model(demo.depth) if use_background and n > 1 else None
        raw = np.full((n, 3, 3), np.nan)
        prior, since = None, 1
        for k in range(n):
            mk = self.track_frame(demo.rgb[k], demo.depth[k], bg, prior, since)
            if not mk.found and prior is not None:
                # re-acquire on the whole frame, still gated by the last good detection
                mk = self.track_frame(demo.rgb[k], demo.depth[k], bg,
                                      replace(prior, pixels={}), since)
            if mk.found:
                raw[k] = np.stack([mk.B, mk.I, mk.T])
                prior, since = mk, 1
            else:
                since += 1
                if since > 3 * max(self.config.max_gap, 1):
                    prior = None  # lost for long: search without gating
            if progress is not None:
                progress(k + 1, n)
        return self.finish(demo.t, raw)

    def finish(self, t: np.ndarray, raw: np.ndarray) -> HandTrajectory:
        """(N, 3, 3) raw detections (NaN = lost) -> interpolated, smoothed :class:`HandTrajectory`."""
        cfg = self.config
        flat = raw.reshape(raw.shape[0], 9).copy()
        found = np.all(np.isfinite(flat), axis=1)
        interpolated = np.zeros(len(t), bool)
        if found.sum() >= 2:
            for a, b in runs(~found):
                if a > 0 and b < len(t) - 1 and b - a + 1 <= cfg.max_gap:
                    interpolated[a:b + 1] = True
            idx = np.flatnonzero(found)
            fill = np.flatnonzero(interpolated)
            for c in range(9):
                flat[fill, c] = np.interp(t[fill], t[idx], flat[idx, c])
        if cfg.smoothing != "none":
            flat = smooth(flat, cfg.smoothing_window, cfg.smoothing, cfg.smoothing_polyorder)
        valid = found | interpolated
        return HandTrajectory(t, flat[:, 0:3], flat[:, 3:6], flat[:, 6:9], valid, interpolated)

    # ------------------------------------------------------------------ checks
    def _check_rgb(self, rgb: np.ndarray) -> np.ndarray:
        rgb = np.asarray(rgb)
        shape = (self.intrinsics.height, self.intrinsics.width, 3)
        if rgb.dtype != np.uint8 or rgb.shape != shape:
            raise InvalidInput(f"rgb frame must be uint8 {shape}, got {rgb.dtype} {rgb.shape}")
        return rgb

    def _check_depth(self, depth: np.ndarray | None) -> np.ndarray:
        if depth is None:
            raise InvalidInput("a depth frame is required (uint16 millimetres aligned with rgb)")
        depth = np.asarray(depth)
        shape = (self.intrinsics.height, self.intrinsics.width)
        if depth.dtype != np.uint16 or depth.shape != shape:
            raise InvalidInput(f"depth frame must be uint16 mm {shape} aligned with rgb, "
                               f"got {depth.dtype} {depth.shape}")
        return depth
