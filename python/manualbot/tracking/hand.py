"""The hand as the thesis describes it: three glove markers per frame and what follows from them.

Markers (robot frame, metres): ``B`` the back of the hand between thumb and index finger (the
hand position), ``I`` the index finger tip, ``T`` the thumb tip. With ``M`` the midpoint of I and T:

* position = B;
* hand frame: z along B->M, y in the plane of B, I, T (the component of T->I orthogonal to z),
  x = y x z completing a right-handed frame;
* orientation as rotation matrix (columns x, y, z), unit quaternion (w, x, y, z; w >= 0) and the
  thesis's axis + angle (unit axis, angle in [0, pi] rad);
* finger distance L = |IT| (metres in the API, millimetres in the CSV like the thesis).

CSV columns (thesis Table 3.1, then the markers): ``t, Pos_x, Pos_y, Pos_z, Orient_x, Orient_y,
Orient_z, Orient_angle, Dist_L, valid, interpolated, B_x ... T_z``; a first comment line names the
units (positions and distances in mm, time in s, angle in rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from manualbot.atomicio import atomic_open
from manualbot.errors import FileFormatError, InvalidInput
from manualbot.kinematics import matrix_to_quaternion

THESIS_COLUMNS = ("Pos_x", "Pos_y", "Pos_z", "Orient_x", "Orient_y", "Orient_z", "Orient_angle", "Dist_L")
MARKER_COLUMNS = tuple(f"{m}_{a}" for m in "BIT" for a in "xyz")
CSV_COLUMNS = ("t", *THESIS_COLUMNS, "valid", "interpolated", *MARKER_COLUMNS)
CSV_UNITS = "# manualbot hand trajectory; units: t [s], Pos/Dist_L/B/I/T [mm], Orient axis [unit], Orient_angle [rad]"
# Unit of every column as written in the CSV ("1" = dimensionless); readers convert mm to m.
CSV_COLUMN_UNITS: dict[str, str] = {
    "t": "s", "Pos_x": "mm", "Pos_y": "mm", "Pos_z": "mm", "Orient_x": "1", "Orient_y": "1", "Orient_z": "1",
    "Orient_angle": "rad", "Dist_L": "mm", "valid": "1", "interpolated": "1", **{c: "mm" for c in MARKER_COLUMNS},
}
# Factor from a file unit to the API's SI unit.
TO_SI: dict[str, tuple[float, str]] = {"mm": (1e-3, "m"), "m": (1.0, "m"), "rad": (1.0, "rad"), "s": (1.0, "s"),
                                       "1": (1.0, "1"), "deg": (float(np.pi / 180), "rad")}


def is_hand_csv(units_note: str) -> bool:
    """True when a CSV's first comment line is the one :meth:`HandTrajectory.to_csv` writes."""
    return units_note.lstrip("# ").startswith(CSV_UNITS.lstrip("# ").split(";")[0])


def hand_csv_to_si(columns: list[str], values: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Columns of a hand CSV (file units: mm, rad, s) converted to m, rad, s; returns the values
    and each column's SI unit."""
    unknown = [c for c in columns if c not in CSV_COLUMN_UNITS]
    if unknown:
        raise InvalidInput(f"not hand-CSV columns: {unknown}; known: {', '.join(CSV_COLUMN_UNITS)}")
    factors = np.array([TO_SI[CSV_COLUMN_UNITS[c]][0] for c in columns])
    return np.asarray(values, float) * factors, [TO_SI[CSV_COLUMN_UNITS[c]][1] for c in columns]


# Distance B -> M assumed when a CSV carries only the thesis's 8 columns (no markers) [m].
NOMINAL_B_TO_M = 0.05


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def hand_frames(B: np.ndarray, I: np.ndarray, T: np.ndarray) -> np.ndarray:  # noqa: E741
    """(N, 3, 3) rotation matrices of the hand frame (columns x, y, z); NaN where undefined."""
    M = 0.5 * (I + T)
    z = _normalize(M - B)
    v = I - T
    y = _normalize(v - np.sum(v * z, axis=-1, keepdims=True) * z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def quaternion_to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) quaternions (w, x, y, z) -> unit axes (N, 3) and angles (N,) in [0, pi] rad.

    The axis of a zero rotation is (0, 0, 1) by convention.
    """
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = q[..., 1:] / s[..., None]
    small = s < 1e-12
    axis = np.where(small[..., None], np.array([0.0, 0.0, 1.0]), axis)
    return axis, angle


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit axes (N, 3) and angles (N,) [rad] -> (N, 3, 3) rotation matrices (Rodrigues)."""
    a = _normalize(np.asarray(axis, dtype=float))
    th = np.asarray(angle, dtype=float)[..., None, None]
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -a[..., 2], a[..., 1], -a[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = a[..., 2], -a[..., 1], a[..., 0]
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)


def rotation_angle_between(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle [rad] of the relative rotation Ra^T Rb, per frame."""
    tr = np.einsum("...ji,...ji->...", Ra, Rb)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


# ---------------------------------------------------------------------------------- filters
def savgol_coefficients(window: int, polyorder: int, deriv: int = 0, dt: float = 1.0) -> np.ndarray:
    """Savitzky-Golay correlation kernel (y[i] = sum_j c[j] x[i + j - window // 2])."""
    if window % 2 != 1 or window < 3:
        raise InvalidInput(f"Savitzky-Golay window must be odd and >= 3, got {window}")
    if not 0 <= deriv <= polyorder < window:
        raise InvalidInput(f"need 0 <= deriv <= polyorder < window, got {deriv}, {polyorder}, {window}")
    half = window // 2
    x = np.arange(-half, half + 1, dtype=float)
    A = np.vander(x, polyorder + 1, increasing=True)
    pinv = np.linalg.pinv(A)
    return pinv[deriv] * float(np.prod(np.arange(1, deriv + 1))) / dt**deriv


def savgol(x: np.ndarray, window: int, polyorder: int = 2, deriv: int = 0, dt: float = 1.0) -> np.ndarray:
    """Savitzky-Golay smoothing or derivative of (N, D) samples along time; the first and last
    ``window // 2`` samples use the polynomial fitted to the first/last window (no padding bias)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    if n < window:
        raise InvalidInput(f"{n} samples are fewer than the Savitzky-Golay window {window}")
    y = filter_columns(x, savgol_coefficients(window, polyorder, deriv, dt))
    half = window // 2
    offs = np.arange(-half, half + 1, dtype=float)
    pinv = np.linalg.pinv(np.vander(offs, polyorder + 1, increasing=True))
    # rows: d^deriv/dt^deriv of the fitted polynomial at the window's own sample offsets
    powers = np.arange(polyorder + 1)
    fact = np.array([np.prod(np.arange(p - deriv + 1, p + 1)) if p >= deriv else 0.0 for p in powers])
    E = np.where(powers >= deriv, fact * offs[:, None] ** np.maximum(powers - deriv, 0), 0.0) / dt**deriv
    C = E @ pinv  # (window, window)
    flat = x.reshape(n, -1)
    out = y.reshape(n, -1)
    out[:half] = C[:half] @ flat[:window]
    out[n - half:] = C[half + 1:] @ flat[n - window:]
    return out.reshape(x.shape)


def filter_columns(x: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Correlate every column of (N, D) ``x`` with a centred 1-D ``kernel`` (edges replicated)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    if x.shape[0] == 0:
        return x.copy()
    k = np.ascontiguousarray(kernel, dtype=np.float64).reshape(-1, 1)
    out = cv2.filter2D(x.reshape(x.shape[0], -1), cv2.CV_64F, k, anchor=(0, k.shape[0] // 2),
                       borderType=cv2.BORDER_REPLICATE)
    return out.reshape(x.shape)


def smooth(x: np.ndarray, window: int = 5, method: str = "moving-average", polyorder: int = 2) -> np.ndarray:
    """Centred smoothing of (N, D) samples along time: ``moving-average`` or ``savgol``.

    NaN rows (lost frames) split the series; each finite run is smoothed on its own.
    """
    if window <= 1:
        return np.array(x, dtype=float)
    if method == "moving-average":
        if window % 2 != 1:
            raise InvalidInput(f"moving-average window must be odd, got {window}")
        kernel = np.full(window, 1.0 / window)
    elif method == "savgol":
        kernel = savgol_coefficients(window, polyorder)
    else:
        raise InvalidInput(f"unknown smoothing method {method!r} (moving-average, savgol)")
    x = np.array(x, dtype=float)
    finite = np.all(np.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    for a, b in runs(finite):
        x[a:b + 1] = filter_columns(x[a:b + 1], kernel)
    return x


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) index pairs of the True runs of a 1-D boolean mask."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(d[::2], d[1::2], strict=True)]


# ---------------------------------------------------------------------------- the trajectory
@dataclass
class HandTrajectory:
    """Glove markers over time and the hand data the thesis derives from them.

    Attributes:
        t: (N,) time stamps [s].
        B, I, T: (N, 3) marker centres [m] in the robot frame; NaN where the hand was lost.
        valid: (N,) True where the markers are known (measured or interpolated).
        interpolated: (N,) True where a short gap was filled by interpolation.
    """

    t: np.ndarray
    B: np.ndarray
    I: np.ndarray  # noqa: E741 - the thesis's marker name
    T: np.ndarray
    valid: np.ndarray | None = None
    interpolated: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        n = self.t.shape[0]
        for name in ("B", "I", "T"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (n, 3):
                raise InvalidInput(f"{name} must have shape ({n}, 3), got {arr.shape}")
            setattr(self, name, arr)
        finite = np.all(np.isfinite(np.hstack([self.B, self.I, self.T])), axis=1)
        self.valid = finite if self.valid is None else np.asarray(self.valid, bool) & finite
        self.interpolated = (np.zeros(n, bool) if self.interpolated is None
                             else np.asarray(self.interpolated, bool))
        if self.valid.shape != (n,) or self.interpolated.shape != (n,):
            raise InvalidInput("valid and interpolated must be (N,) masks")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def position(self) -> np.ndarray:
        """(N, 3) hand position = marker B [m]."""
        return self.B

    @property
    def rotation(self) -> np.ndarray:
        """(N, 3, 3) hand-frame rotation matrices (columns x, y, z in the robot frame)."""
        return hand_frames(self.B, self.I, self.T)

    @property
    def quaternion(self) -> np.ndarray:
        """(N, 4) unit quaternions in **w, x, y, z** order (scalar first), w >= 0; NaN where lost.

        ROS / tf (``geometry_msgs/Quaternion``) use x, y, z, w: see :attr:`quaternion_xyzw`."""
        q = matrix_to_quaternion(np.nan_to_num(self.rotation))
        q[~self.valid] = np.nan
        return q

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """(N, 4) the same unit quaternions in **x, y, z, w** order (scalar last), as ROS and tf."""
        return self.quaternion[:, [1, 2, 3, 0]]

    @property
    def axis_angle(self) -> tuple[np.ndarray, np.ndarray]:
        """The thesis's orientation: unit axes (N, 3) and angles (N,) [rad]."""
        axis, angle = quaternion_to_axis_angle(self.quaternion)
        return axis, angle

    @property
    def finger_distance(self) -> np.ndarray:
        """(N,) finger distance L = |IT| [m]."""
        return np.linalg.norm(self.I - self.T, axis=1)

    def gaps(self) -> list[tuple[int, int]]:
        """Inclusive (start, end) frame ranges where the hand is lost."""
        return runs(~self.valid)

    def as_8d(self) -> np.ndarray:
        """(N, 8) thesis state: position [m], unit axis, angle [rad], finger distance [m]."""
        axis, angle = self.axis_angle
        return np.column_stack([self.position, axis, angle, self.finger_distance])

    # ------------------------------------------------------------------------------ CSV
    def to_csv(self, path: str | Path) -> Path:
        """Write the thesis's Table 3.1 columns (mm) plus validity flags and the markers (mm)."""
        path = Path(path)
        axis, angle = self.axis_angle
        data = np.column_stack([
            self.t, self.position * 1e3, axis, angle, self.finger_distance * 1e3,
            self.valid.astype(float), self.interpolated.astype(float),
            self.B * 1e3, self.I * 1e3, self.T * 1e3,
        ])
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = ["%.6f"] + ["%.4f"] * 3 + ["%.7f"] * 4 + ["%.4f", "%d", "%d"] + ["%.4f"] * 9
        with atomic_open(path, "w") as fh:
            fh.write(CSV_UNITS + "\n" + ",".join(CSV_COLUMNS) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt=fmt)
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> HandTrajectory:
        """Read :meth:`to_csv` output, or a thesis-style 8-D CSV ``t,x,y,z,ox,oy,oz,angle,dist``
        (mm, rad) whose markers are then rebuilt from the pose with |BM| = 5 cm."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no hand trajectory at {path}")
        if path.is_dir():
            raise FileFormatError(f"{path}: is a folder, expected a hand-trajectory CSV")
        header, skip = None, 0
        with path.open(encoding="utf-8", errors="replace") as fh:
            for skip, line in enumerate(fh, start=1):  # noqa: B007 - skip counts header lines
                if line.strip() and not line.startswith("#"):
                    header = line
                    break
        if header is None:
            raise FileFormatError(f"{path}: empty file (needs a header line and rows)")
        cols = [c.strip() for c in header.split(",")]
        try:
            data = np.loadtxt(path, delimiter=",", comments="#", skiprows=skip, ndmin=2)
        except ValueError as err:
            raise FileFormatError(f"{path}: malformed rows ({err})") from err
        if data.shape[0] == 0:
            raise FileFormatError(f"{path}: no data rows")
        if data.shape[1] != len(cols):
            raise FileFormatError(f"{path}: rows have {data.shape[1]} values, header names {len(cols)}")
        idx = {c: k for k, c in enumerate(cols)}
        if all(c in idx for c in ("t", *MARKER_COLUMNS)):
            mk = data[:, [idx[c] for c in MARKER_COLUMNS]] * 1e-3
            valid = data[:, idx["valid"]] > 0.5 if "valid" in idx else None
            interp = data[:, idx["interpolated"]] > 0.5 if "interpolated" in idx else None
            return cls(data[:, idx["t"]], mk[:, 0:3], mk[:, 3:6], mk[:, 6:9], valid, interp)
        short = ("t", "x", "y", "z", "ox", "oy", "oz", "angle", "dist")
        thesis = ("t", *THESIS_COLUMNS)
        for names in (thesis, short):
            if all(c in idx for c in names):
                v = data[:, [idx[c] for c in names]]
                return cls.from_pose(v[:, 0], v[:, 1:4] * 1e-3, v[:, 4:7], v[:, 7], v[:, 8] * 1e-3)
        raise FileFormatError(
            f"{path}: columns {cols} are neither manualbot's ({', '.join(CSV_COLUMNS[:3])} ...) "
            f"nor the thesis's 8-D ({', '.join(short)})")

    @classmethod
    def from_pose(cls, t: np.ndarray, position: np.ndarray, axis: np.ndarray, angle: np.ndarray,
                  finger_distance: np.ndarray, b_to_m: float = NOMINAL_B_TO_M) -> HandTrajectory:
        """Rebuild markers from position [m], axis-angle [rad] and finger distance [m]:
        M = B + b_to_m * z, I/T = M +- L/2 * y."""
        R = axis_angle_to_matrix(axis, angle)
        B = np.asarray(position, float)
        L = np.asarray(finger_distance, float)[:, None]
        M = B + b_to_m * R[:, :, 2]
        return cls(t, B, M + 0.5 * L * R[:, :, 1], M - 0.5 * L * R[:, :, 1])
