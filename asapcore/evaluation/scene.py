"""Synthetic scenes with parallax, rendered by ray casting, with exact correspondences.

A scene is a few textured rectangles in 3-D (two facades at different depths and a ground
plane) and two pinhole cameras with different centres, focal lengths and roll.  Because the
surfaces are planes, every pixel of the first view that sees a surface has one exact
counterpart in the second view (the ray's hit point projected into the second camera), and a
straight segment lying on one surface stays straight in both views.  That is the ground
truth the evaluation needs where no global homography exists.

Coordinates: world x right, y down, z forward (as image coordinates extended by depth);
pixels are 0-based centres as elsewhere in the package.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Camera", "Plane", "Scene", "default_scenes", "look_rotation"]

SKY = -1


def look_rotation(yaw_deg: float = 0.0, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """World-to-camera rotation of a camera turned by yaw (about y), pitch (about x), roll (about z)."""
    y, p, r = np.radians([yaw_deg, pitch_deg, roll_deg])
    Ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    # camera-to-world is Ry Rx Rz; its transpose maps world directions into the camera
    return (Ry @ Rx @ Rz).T


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: ``x_cam = R (X - centre)``, pixel = ``K x_cam`` dehomogenised."""

    centre: tuple[float, float, float]
    R: np.ndarray
    focal: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.focal, 0, (self.width - 1) / 2], [0, self.focal, (self.height - 1) / 2], [0, 0, 1.0]])

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels of world points (n, 3) and their depths (n,)."""
        c = (np.asarray(X, dtype=float) - np.asarray(self.centre)) @ self.R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = c[:, :2] / c[:, 2:3] * self.focal + np.array([(self.width - 1) / 2, (self.height - 1) / 2])
        return uv, c[:, 2]

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """World directions (n, 3) of the rays through pixels (n, 2) (not normalised)."""
        p = np.asarray(pixels, dtype=float)
        d = np.c_[(p[:, 0] - (self.width - 1) / 2) / self.focal, (p[:, 1] - (self.height - 1) / 2) / self.focal, np.ones(len(p))]
        return d @ self.R  # R^T applied to each row

    def inside(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        return (
            (uv[:, 0] >= margin - 0.5) & (uv[:, 0] <= self.width - 0.5 - margin)
            & (uv[:, 1] >= margin - 0.5) & (uv[:, 1] <= self.height - 0.5 - margin)
        )


@dataclass(frozen=True)
class Plane:
    """A textured rectangle ``origin + u U + v V``, ``u`` in [0, extent[0]], ``v`` in [0, extent[1]]."""

    origin: tuple[float, float, float]
    U: tuple[float, float, float]
    V: tuple[float, float, float]
    extent: tuple[float, float]
    texture: str = "facade"  # "facade" or "ground"
    tone: float = 0.6
    period: tuple[float, float] = (2.2, 3.0)

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.U, self.V)
        return n / np.linalg.norm(n)

    def intersect(self, centre, dirs: np.ndarray):
        """Ray parameter ``t`` (inf where missed) and in-plane ``(u, v)`` of rays ``centre + t d``."""
        o = np.asarray(self.origin, dtype=float)
        n = self.normal
        c = np.asarray(centre, dtype=float)
        den = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((o - c) @ n) / den
        hit = c + t[:, None] * dirs
        rel = hit - o
        u = rel @ np.asarray(self.U, dtype=float)
        v = rel @ np.asarray(self.V, dtype=float)
        ok = np.isfinite(t) & (t > 1e-6) & (u >= 0) & (u <= self.extent[0]) & (v >= 0) & (v <= self.extent[1])
        return np.where(ok, t, np.inf), u, v

    def shade(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Grey level in [0, 1] of the texture at ``(u, v)`` (metres on the surface)."""
        g = np.full(u.shape, self.tone)
        # fine grain, so that the image has texture between the strong edges
        grain = 0.04 * np.sin(37.0 * u + 3.1 * np.sin(11.0 * v)) * np.sin(29.0 * v + 1.7)
        if self.texture == "ground":
            pu, pv = self.period
            fu, fv = np.mod(u, pu) / pu, np.mod(v, pv) / pv
            joint = (fu < 0.05) | (fv < 0.05)
            checker = ((np.floor(u / pu) + np.floor(v / pv)) % 2) * 0.12
            return np.clip(g + checker - 0.35 * joint + grain, 0, 1)
        pu, pv = self.period
        fu, fv = np.mod(u, pu) / pu, np.mod(v, pv) / pv
        col, row = np.floor(u / pu), np.floor(v / pv)
        window = (fu > 0.25) & (fu < 0.75) & (fv > 0.25) & (fv < 0.8)
        frame = (fu > 0.2) & (fu < 0.8) & (fv > 0.2) & (fv < 0.85) & ~window
        pane = 0.15 + 0.1 * np.mod(col * 7 + row * 3, 3) / 2  # windows of slightly different darkness
        cornice = np.mod(v, pv) < 0.12
        g = np.where(cornice, g + 0.25, g)
        g = np.where(frame, 0.92, g)
        g = np.where(window, pane, g)
        return np.clip(g + grain, 0, 1)


@dataclass
class Scene:
    """Planes seen by two cameras; ``first`` is the moving view, ``second`` the reference."""

    name: str
    planes: list
    first: Camera
    second: Camera
    sky: float = 0.85
    _cache: dict = field(default_factory=dict, repr=False)

    def cast(self, camera: Camera, pixels: np.ndarray):
        """Nearest plane index (SKY = -1 where none), ray parameter and ``(u, v)`` per pixel."""
        d = camera.rays(pixels)
        best = np.full(len(d), np.inf)
        idx = np.full(len(d), SKY, dtype=np.int64)
        uu = np.zeros(len(d))
        vv = np.zeros(len(d))
        for k, pl in enumerate(self.planes):
            t, u, v = pl.intersect(camera.centre, d)
            nearer = t < best
            best = np.where(nearer, t, best)
            idx = np.where(nearer, k, idx)
            uu = np.where(nearer, u, uu)
            vv = np.where(nearer, v, vv)
        return idx, best, uu, vv, d

    def _grid(self, camera: Camera, sub: int):
        off = (np.arange(sub) + 0.5) / sub - 0.5
        xs = (np.arange(camera.width)[:, None] + off[None, :]).ravel()
        ys = (np.arange(camera.height)[:, None] + off[None, :]).ravel()
        X, Y = np.meshgrid(xs, ys)
        return np.c_[X.ravel(), Y.ravel()]

    def render(self, which: str = "first", supersample: int = 2) -> np.ndarray:
        """The view in grey, uint8 (supersampled ``supersample``^2 times per pixel)."""
        key = ("render", which, supersample)
        if key not in self._cache:
            cam = self.first if which == "first" else self.second
            px = self._grid(cam, supersample)
            idx, _, u, v, _ = self.cast(cam, px)
            grey = np.full(len(px), self.sky)
            for k, pl in enumerate(self.planes):
                m = idx == k
                grey[m] = pl.shade(u[m], v[m])
            s = supersample
            img = grey.reshape(cam.height, s, cam.width, s).mean(axis=(1, 3))
            self._cache[key] = np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)
        return self._cache[key]

    def labels(self, which: str = "first") -> np.ndarray:
        """Plane index seen at each pixel centre (SKY where none), shape (height, width)."""
        key = ("labels", which)
        if key not in self._cache:
            cam = self.first if which == "first" else self.second
            px = self._grid(cam, 1)
            idx = self.cast(cam, px)[0]
            self._cache[key] = idx.reshape(cam.height, cam.width)
        return self._cache[key]

    def world_points(self, pixels: np.ndarray, plane: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """3-D points seen at first-view pixels (n, 2), and their plane index.

        With ``plane`` given, each ray is intersected with that plane (even if it is hidden
        there), as needed to carry a segment known to lie on it.
        """
        pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
        if plane is None:
            idx, t, _, _, d = self.cast(self.first, pixels)
            return np.asarray(self.first.centre) + t[:, None] * d, idx
        d = self.first.rays(pixels)
        out = np.full((len(pixels), 3), np.nan)
        for k in np.unique(plane):
            m = plane == k
            pl = self.planes[int(k)]
            n = pl.normal
            c = np.asarray(self.first.centre)
            t = ((np.asarray(pl.origin) - c) @ n) / (d[m] @ n)
            out[m] = c + t[:, None] * d[m]
        return out, np.asarray(plane)

    def visible_in_second(self, X: np.ndarray, plane: np.ndarray, margin: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Second-view pixels of world points and whether each is seen there.

        Seen: in frame, in front of the camera, and nothing nearer on its ray (a point on the
        silhouette of its plane counts as seen, as a person sees a building's edge).
        """
        uv, depth = self.second.project(X)
        ok = np.isfinite(uv).all(axis=1) & (depth > 0) & self.second.inside(uv, margin)
        if ok.any():
            sel = np.flatnonzero(ok)
            _, t, _, _, d = self.cast(self.second, uv[sel])
            dist = np.linalg.norm(X[sel] - np.asarray(self.second.centre), axis=1) / np.linalg.norm(d, axis=1)
            ok[sel] = t >= dist * (1 - 1e-6) - 1e-6
        return uv, ok

    def correspondences(self, pixels: np.ndarray):
        """Second-view positions of first-view pixels, and a mask of those with a true counterpart."""
        X, idx = self.world_points(pixels)
        uv, ok = self.visible_in_second(X, idx)
        return uv, ok & (idx != SKY)

    def heldout(self, count: int, rng: np.random.Generator, avoid_edges: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
        """``count`` random first-view points on surfaces seen in both views, with their images.

        Points within ``avoid_edges`` px of an occlusion or surface boundary are skipped: there
        the true map is discontinuous and one sub-pixel position decides which side is meant.
        """
        cam = self.first
        lab = self.labels("first")
        r = int(np.ceil(avoid_edges))
        pts: list[np.ndarray] = []
        dst: list[np.ndarray] = []
        while sum(len(p) for p in pts) < count:
            cand = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(4 * count, 2))
            ci = np.round(cand).astype(int)
            k0 = lab[ci[:, 1], ci[:, 0]]
            same = k0 != SKY
            for dx in (-r, 0, r):
                for dy in (-r, 0, r):
                    xx = np.clip(ci[:, 0] + dx, 0, cam.width - 1)
                    yy = np.clip(ci[:, 1] + dy, 0, cam.height - 1)
                    same &= lab[yy, xx] == k0
            cand = cand[same]
            uv, ok = self.correspondences(cand)
            pts.append(cand[ok])
            dst.append(uv[ok])
        return np.concatenate(pts)[:count], np.concatenate(dst)[:count]


def _facade(x0, x1, z0, z1, top, ground, tone, period):
    """A vertical facade from (x0, z0) to (x1, z1), from height ``top`` down to the ground."""
    U = np.array([x1 - x0, 0.0, z1 - z0])
    width = float(np.linalg.norm(U))
    return Plane((x0, top, z0), tuple(U / width), (0.0, 1.0, 0.0), (width, ground - top), "facade", tone, period)


def default_scenes(width: int = 800, height: int = 600) -> list[Scene]:
    """Four street scenes: a near and a far facade over a ground plane, two cameras each.

    The second camera stands about a metre aside and 1-2.5 m back or forward, with another focal
    length (zoom) and a few degrees of roll, as a re-photographer standing elsewhere with
    another lens.
    """
    PITCH = 6.0  # both look slightly up: the ground starts some metres away, as in street photos
    ground_y = 1.6  # the cameras are 1.6 m above the ground
    ground = Plane((-40.0, ground_y, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (80.0, 80.0), "ground", 0.45, (1.5, 1.5))
    scenes = []
    specs = [
        # name, near facade (x0, x1, z0, z1, top), far facade, camera 2 (centre, yaw, pitch, roll, focal)
        ("street A", (-9.0, 1.0, 16.0, 17.0, -9.0), (-2.0, 16.0, 30.0, 34.0, -14.0), ((0.8, -0.1, -1.5), -2.0, 1.0, 3.0, 760.0)),
        ("street B", (-12.0, -1.0, 14.0, 12.0, -7.0), (-4.0, 14.0, 26.0, 26.0, -12.0), ((-1.2, 0.2, 1.0), 3.0, -1.0, -2.0, 650.0)),
        ("street C", (0.5, 10.0, 12.0, 15.0, -8.0), (-14.0, 3.0, 28.0, 24.0, -13.0), ((0.5, -0.3, -2.5), 1.5, 0.5, 4.0, 820.0)),
        # a careful re-photographer: 30 cm off, nearly the same lens
        ("street D", (-10.0, 0.0, 18.0, 16.0, -9.0), (-3.0, 15.0, 30.0, 31.0, -13.0), ((0.3, 0.05, -0.4), -1.0, 0.5, 1.5, 720.0)),
    ]
    for name, near, far, (c2, yaw, pitch, roll, f2) in specs:
        planes = [
            _facade(*near[:4], near[4], ground_y, 0.62, (2.0, 2.8)),
            _facade(*far[:4], far[4], ground_y, 0.52, (2.6, 3.2)),
            ground,
        ]
        first = Camera((0.0, 0.0, 0.0), look_rotation(0.0, PITCH, 0.0), 700.0, width, height)
        second = Camera(c2, look_rotation(yaw, PITCH + pitch, roll), f2, width, height)
        scenes.append(Scene(name, planes, first, second))
    return scenes
