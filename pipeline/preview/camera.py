"""Preview cameras: a fixed camera framed on the whole animation, a camera that follows
the character, and a turntable that orbits it once over the shot.

Every camera looks at the character from a three-quarter view a little above it, with
the stage's up axis up (``"Y"``: the front is +Z; ``"Z"``: the front is -Y, as in Maya
and Blender). Framing is computed from the points of every frame, so that nothing leaves
the picture:

* fixed: the tightest perspective frustum of the given direction that holds every point
  of every frame (the apex of the wedge that the frustum's side planes make around the
  points), then moved back so that the points fill ``fill`` of the frame;
* follow: the same direction, aimed at each frame's bounding-box centre (smoothed over
  a few frames), at the distance that holds the frame with the largest spread;
* turntable: aimed at the bounding-box centre of the whole animation, the azimuth going
  once round over the shot (frame ``i`` of ``n`` at ``360 i / n`` degrees, so frame
  ``n`` would be frame 0 again), at the distance that holds every frame from every
  angle of the orbit.

`shot_cameras` picks one of the three by name and frames it beside a strip kept clear
on the right of the image (for a colour bar), shifting the lens to keep the picture
centred in what is left.

Lengths are stage units; angles are degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Camera", "ViewSpec", "up_vector", "Bounds", "fixed_camera", "follow_cameras",
           "turntable_cameras", "orbit_camera", "MODES", "shot_cameras"]

#: The camera modes of `shot_cameras`.
MODES = ("fixed", "follow", "turntable")


@dataclass(frozen=True)
class Camera:
    """A perspective pinhole camera.

    Attributes
    ----------
    eye, target, up : (3,) float
        World-space position, the point looked at, and the world's up direction.
    fov_y : float
        Vertical field of view, degrees.
    shift : (float, float)
        Lens shift: where the optical axis meets the image, from its centre, as
        fractions of the width (positive right) and height (positive up). A shift of
        (-0.05, 0) frames the picture 5% of the width left of centre (e.g. to leave room
        for a colour bar on the right).
    """

    eye: tuple
    target: tuple
    up: tuple
    fov_y: float = 30.0
    shift: tuple = (0.0, 0.0)

    def centre_pixels(self, width: int, height: int) -> tuple:
        """(x, y) pixel where the optical axis meets an image of that size."""
        return (width * (0.5 + self.shift[0]), height * (0.5 - self.shift[1]))

    def basis(self) -> np.ndarray:
        """(3, 3) float64 rows: right, up, forward (unit, world space)."""
        f = np.asarray(self.target, dtype=np.float64) - np.asarray(self.eye, dtype=np.float64)
        f /= np.linalg.norm(f)
        r = np.cross(f, np.asarray(self.up, dtype=np.float64))
        nr = np.linalg.norm(r)
        if nr < 1e-9:  # looking straight along up: any right will do
            r = np.cross(f, [1.0, 0.0, 0.0] if abs(f[0]) < 0.9 else [0.0, 1.0, 0.0])
            nr = np.linalg.norm(r)
        r /= nr
        u = np.cross(r, f)
        return np.stack([r, u, f])

    def focal_pixels(self, height: int) -> float:
        """Focal length in pixels for an image `height` pixels tall."""
        return 0.5 * height / np.tan(np.radians(self.fov_y) / 2)

    def project(self, points, width: int, height: int) -> np.ndarray:
        """(n, 3) pixel x (right), pixel y (down) and depth of world points (n, 3),
        pixel (0, 0) the image's top-left corner."""
        B = self.basis()
        C = (np.asarray(points, dtype=np.float64) - np.asarray(self.eye)) @ B.T
        f = self.focal_pixels(height)
        cx, cy = self.centre_pixels(width, height)
        return np.stack([cx + f * C[:, 0] / C[:, 2], cy - f * C[:, 1] / C[:, 2], C[:, 2]],
                        axis=1)


@dataclass(frozen=True)
class ViewSpec:
    """Where the preview camera looks from and how tightly it frames.

    Attributes
    ----------
    azimuth : float
        Degrees around the up axis from the front, positive towards +X.
    elevation : float
        Degrees above the horizontal.
    fov_y : float
        Vertical field of view, degrees.
    fill : float
        Fraction of the frame (along its tighter axis) that the framed points fill.
    """

    azimuth: float = 35.0
    elevation: float = 14.0
    fov_y: float = 30.0
    fill: float = 0.86


def up_vector(up_axis: str) -> np.ndarray:
    """The world's up direction of a stage whose upAxis is ``"Y"`` or ``"Z"``."""
    if up_axis == "Y":
        return np.array([0.0, 1.0, 0.0])
    if up_axis == "Z":
        return np.array([0.0, 0.0, 1.0])
    raise ValueError(f"up axis must be 'Y' or 'Z', got {up_axis!r}")


def _direction(up_axis: str, azimuth: float, elevation: float) -> np.ndarray:
    """Unit vector from the target towards the eye."""
    a, e = np.radians(azimuth), np.radians(elevation)
    if up_axis == "Y":
        front, side, up = np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    else:
        front, side, up = np.array([0, -1.0, 0]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    return np.cos(e) * (np.cos(a) * front + np.sin(a) * side) + np.sin(e) * up


@dataclass
class Bounds:
    """Accumulates what framing needs from the points of every frame (stage units).

    Call `add` with the points of each frame (or chunk of frames); the cameras are then
    fitted from what it kept: per frame, the bounding box and a sample of points."""

    samples_per_frame: int = 1500

    def __post_init__(self):
        self.lo: list = []
        self.hi: list = []
        self.sample: list = []

    def add(self, points) -> None:
        """points: (F, n, 3) float, one entry per frame (all meshes concatenated)."""
        P = np.asarray(points, dtype=np.float64)
        self.lo.append(P.min(axis=1))
        self.hi.append(P.max(axis=1))
        n = P.shape[1]
        step = max(1, n // self.samples_per_frame)
        # every step-th point plus each frame's extreme points along the axes
        ext = np.concatenate([P.argmin(axis=1), P.argmax(axis=1)], axis=1)  # (F, 6)
        sub = P[:, ::step]
        extreme = np.take_along_axis(P, ext[:, :, None], axis=1)
        self.sample.append(np.concatenate([sub, extreme], axis=1))

    @property
    def frame_lo(self) -> np.ndarray:
        return np.concatenate(self.lo)

    @property
    def frame_hi(self) -> np.ndarray:
        return np.concatenate(self.hi)

    @property
    def points(self) -> np.ndarray:
        """(F, m, 3) sampled points of every frame."""
        return np.concatenate(self.sample)

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.frame_lo.min(axis=0) + self.frame_hi.max(axis=0))

    @property
    def size(self) -> float:
        """Diagonal of the bounding box of the whole animation."""
        return float(np.linalg.norm(self.frame_hi.max(axis=0) - self.frame_lo.min(axis=0)))


def _tans(view: ViewSpec, width: int, height: int):
    tv = np.tan(np.radians(view.fov_y) / 2) * view.fill
    return tv * width / height, tv


def fixed_camera(bounds: Bounds, up_axis: str, width: int, height: int,
                 view: ViewSpec = ViewSpec()) -> Camera:
    """One camera that holds every point of every frame."""
    up = up_vector(up_axis)
    d = _direction(up_axis, view.azimuth, view.elevation)
    probe = Camera(tuple(bounds.centre + d), tuple(bounds.centre), tuple(up), view.fov_y)
    B = probe.basis()
    X = bounds.points.reshape(-1, 3) @ B.T  # (right, up, forward) coordinates
    th, tv = _tans(view, width, height)
    # side planes of the frustum: x - c <= t (z - e) and c - x <= t (z - e)
    a_h, b_h = np.min(X[:, 0] + th * X[:, 2]), np.max(X[:, 0] - th * X[:, 2])
    a_v, b_v = np.min(X[:, 1] + tv * X[:, 2]), np.max(X[:, 1] - tv * X[:, 2])
    cx, cy = 0.5 * (a_h + b_h), 0.5 * (a_v + b_v)
    ez = min((a_h - b_h) / (2 * th), (a_v - b_v) / (2 * tv))
    ez = min(ez, X[:, 2].min() - 1e-3 * max(bounds.size, 1e-12))  # in front of every point
    eye = B.T @ np.array([cx, cy, ez])
    target = B.T @ np.array([cx, cy, X[:, 2].mean()])
    return Camera(tuple(eye), tuple(target), tuple(up), view.fov_y)


def _distance(X, th: float, tv: float) -> float:
    """Smallest distance back from the target (origin of X's (right, up, forward)
    coordinates) at which every point of X lies in the frustum."""
    return float(np.max(np.maximum(np.abs(X[:, 0]) / th, np.abs(X[:, 1]) / tv) - X[:, 2]))


def orbit_camera(target, up_axis: str, distance: float, azimuth: float,
                 view: ViewSpec = ViewSpec()) -> Camera:
    """The camera at `distance` from `target` in the direction (azimuth, view.elevation)."""
    d = _direction(up_axis, azimuth, view.elevation)
    t = np.asarray(target, dtype=np.float64)
    return Camera(tuple(t + distance * d), tuple(t), tuple(up_vector(up_axis)), view.fov_y)


def _smooth(centres: np.ndarray, radius: int = 2) -> np.ndarray:
    """Centres (F, 3) averaged over a window of 2 radius + 1 frames (edges clamped)."""
    F = centres.shape[0]
    idx = np.clip(np.arange(F)[:, None] + np.arange(-radius, radius + 1)[None], 0, F - 1)
    return centres[idx].mean(axis=1)


def follow_cameras(bounds: Bounds, up_axis: str, width: int, height: int,
                   view: ViewSpec = ViewSpec()) -> list:
    """One camera per frame, translating with the character."""
    centres = _smooth(0.5 * (bounds.frame_lo + bounds.frame_hi))
    probe = orbit_camera(centres[0], up_axis, 1.0, view.azimuth, view)
    B = probe.basis()
    th, tv = _tans(view, width, height)
    X = (bounds.points - centres[:, None]) @ B.T
    dist = _distance(X.reshape(-1, 3), th, tv)
    return [orbit_camera(c, up_axis, dist, view.azimuth, view) for c in centres]


def turntable_cameras(bounds: Bounds, up_axis: str, width: int, height: int,
                      view: ViewSpec = ViewSpec(), n_frames: int | None = None) -> list:
    """One camera per frame of `bounds`, orbiting the animation's centre once every
    `n_frames` frames (default: once over the shot)."""
    F = bounds.frame_lo.shape[0]
    n = F if n_frames is None else int(n_frames)
    if n < 1:
        raise ValueError(f"a turn needs at least one frame, got {n}")
    centre = bounds.centre
    th, tv = _tans(view, width, height)
    P = bounds.points.reshape(-1, 3) - centre
    # modulo a turn: frame n is exactly frame 0 again
    angles = np.mod(view.azimuth + 360.0 * np.arange(F) / n, 360.0)
    probe_angles = np.concatenate([angles, view.azimuth + np.arange(0, 360, 15.0)])
    dist = 0.0
    for a in probe_angles:
        B = orbit_camera(centre, up_axis, 1.0, a, view).basis()
        dist = max(dist, _distance(P @ B.T, th, tv))
    return [orbit_camera(centre, up_axis, dist, a, view) for a in angles]


def shot_cameras(bounds: Bounds, up_axis: str, mode: str, width: int, height: int,
                 view: ViewSpec = ViewSpec(), reserve: int = 0,
                 n_frames: int | None = None, rows: tuple = (0, 0)) -> list:
    """One camera per frame of `bounds` for an image `width` x `height` pixels.

    mode : one of `MODES`. reserve : pixels on the right kept clear (at most half the
    width is given up). rows : (top, bottom) pixels kept clear above and below (for
    text; at most half the height is given up). The points are framed in the smaller
    image that is left, with the same vertical field of view, and the lens shifted so
    that the optical axis meets the image at that smaller image's centre.
    n_frames : turntable frames per turn."""
    fw = max(width - reserve, width // 2)
    top, bottom = (max(0, int(r)) for r in rows)
    if top + bottom > height // 2:
        k = (height // 2) / (top + bottom)
        top, bottom = int(top * k), int(bottom * k)
    fh = height - top - bottom
    # framing a region fh tall in an image `height` tall with the same field of view:
    # the points fill `fill` of fh, the region's aspect is fw / fh
    fit_view = replace(view, fill=view.fill * fh / height)
    fit_w = fw * height / fh
    F = bounds.frame_lo.shape[0]
    if mode == "fixed":
        cams = [fixed_camera(bounds, up_axis, fit_w, height, fit_view)] * F
    elif mode == "follow":
        cams = follow_cameras(bounds, up_axis, fit_w, height, fit_view)
    elif mode == "turntable":
        cams = turntable_cameras(bounds, up_axis, fit_w, height, fit_view, n_frames=n_frames)
    else:
        raise ValueError(f"camera must be one of {MODES}, got {mode!r}")
    if fw != width or fh != height:
        shift = (0.5 * fw / width - 0.5, 0.5 - (top + 0.5 * fh) / height)
        cams = [replace(c, shift=shift) for c in cams]
    return cams
