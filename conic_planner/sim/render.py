"""The camera's view of the world: the wall by its exact homography, the threat by
its exact projected silhouette, optional sensor noise.

A world point on the wall is ``X = M [i, j, 1]ᵀ`` (texture pixel (i, j), see
:meth:`Background.texture_to_world`); eq. (6) maps it to the image by
``x ~ K R (X − c) = K R (M − c e₃ᵀ) [i, j, 1]ᵀ``: the homography
``G = K R (M − c e₃ᵀ)`` that ``cv2.warpPerspective`` applies to the texture
(rendered at ``supersample``× and area-averaged down, for anti-aliasing, wherever
an image pixel covers more than :data:`MINIFY_AREA` texture pixels; bilinear
sampling alone elsewhere). Pixels
whose ray meets the wall behind the camera, or never, get the wall's ``fill``.
Sensor noise is :func:`gaussian_noise`.

The sphere of centre P and radius r, at camera coordinates ``Pc``, covers the
pixels whose ray ``d = K⁻¹ [x, y, 1]ᵀ`` is within the angle ``α₀ = asin(r/‖Pc‖)``
of ``Pc``: a conic in the image. Its edge pixels are area-covered to first order:
coverage ``clip(½ − (α − α₀)/δ, 0, 1)`` with δ the pixel's angular size.
"""

from __future__ import annotations

import functools
import math
import os
import time

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.camera import Camera
from conic_planner.sim.world import Background
from conic_planner.validation import (
    MAX_COORDINATE,
    as_bool,
    as_generator,
    as_in_range,
    as_int,
    as_positive,
    as_vector,
)

__all__ = [
    "RenderJob",
    "coverage_window",
    "dual_conic",
    "gaussian_noise",
    "minifies",
    "noise_seed",
    "render",
    "render_async",
    "sensor_noise",
    "sphere_box",
    "sphere_conic",
    "sphere_coverage",
    "to_uint8",
    "wall_depth",
    "wall_homography",
]


def _checked(camera, *backgrounds) -> None:
    """Raise :class:`InputError` unless ``camera`` is a Camera (and each of
    ``backgrounds`` a Background)."""
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
    for background in backgrounds:
        if not isinstance(background, Background):
            raise InputError(
                "background must be a conic_planner.sim.Background, got "
                f"{type(background).__name__}"
            )


def _image_size(size) -> tuple[int, int]:
    """``size = (W, H)`` [pixels] as two whole numbers ≥ 1, or :class:`InputError`."""
    if not (isinstance(size, tuple | list) and len(size) == 2):
        raise InputError(f"size must be (width, height) in pixels, got {size!r}")
    return as_int("the image width", size[0], 1), as_int("the image height", size[1], 1)


def _sphere(camera, center, radius) -> tuple[NDArray[np.float64], float]:
    """``(Pc, r)``: a sphere's centre [m] in camera coordinates and its radius [m],
    validated."""
    _checked(camera)
    center = as_vector("the sphere's center", center, 3, InputError, MAX_COORDINATE)
    radius = as_positive("the sphere's radius", radius, InputError, MAX_COORDINATE)
    return camera.to_camera(center), radius


def wall_homography(camera: Camera, background: Background) -> NDArray[np.float64]:
    """``G = K R (M − c e₃ᵀ)``: texture pixels to image pixels (homogeneous)."""
    _checked(camera, background)
    M = background.texture_to_world()
    shifted = M - np.outer(camera.position, [0.0, 0.0, 1.0])
    return camera.K @ camera.R @ shifted


def _ray_dz(camera: Camera, size) -> NDArray[np.float64]:
    """The world Z component of each pixel's ray ``d = Rᵀ K⁻¹ [x, y, 1]ᵀ``, (H, W):
    affine in the pixel, so a row and a column broadcast to the whole grid."""
    W, H = size
    r = (camera.R.T @ camera.K_inv)[2]
    ii = np.arange(W, dtype=np.float64)[None, :]
    jj = np.arange(H, dtype=np.float64)[:, None]
    return r[0] * ii + r[1] * jj + r[2]


def _wall_visible(camera: Camera, background: Background, size) -> NDArray[np.bool_]:
    """The pixels whose ray meets the wall in front of the camera."""
    dz = _ray_dz(camera, size)
    ahead = background.distance - camera.position[2]
    return (dz * ahead > 0) & (np.abs(dz) > 1e-12)


def sphere_conic(camera: Camera, center, radius: float) -> NDArray[np.float64]:
    """The 3 × 3 conic ``C`` of the sphere's silhouette: pixel x is inside when
    ``xᵀ C x ≥ 0`` (and the ray points towards the sphere).

    ``C = K⁻ᵀ (Pc Pcᵀ − (‖Pc‖² − r²) I) K⁻¹``: the rays at angle ``asin(r/‖Pc‖)``
    from ``Pc``.
    """
    return _conic_at(camera, *_sphere(camera, center, radius))


def _conic_at(camera: Camera, Pc: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    """:func:`sphere_conic` of the sphere at camera coordinates ``Pc``."""
    dist2 = float(Pc @ Pc)
    if dist2 <= radius * radius:
        raise InputError("the camera is inside the threat's sphere")
    Q = np.outer(Pc, Pc) - (dist2 - radius * radius) * np.eye(3)
    return camera.K_inv.T @ Q @ camera.K_inv


def sphere_box(camera: Camera, center, radius: float, size, margin: int = 2):
    """``(rows, cols)`` slices of the pixels the sphere's silhouette can touch (its
    bounding box from the dual conic, grown by ``margin`` pixels for the edge ramp,
    clipped to the image), the whole image when the silhouette is not a bounded
    ellipse, or None when the sphere is behind the camera or off the image."""
    W, H = _image_size(size)
    return _box_at(camera, *_sphere(camera, center, radius), W, H, as_int("margin", margin))


def _box_at(camera: Camera, Pc: NDArray[np.float64], radius: float, W: int, H: int, margin: int):
    """:func:`sphere_box` of the sphere at camera coordinates ``Pc``."""
    dist2 = float(Pc @ Pc)
    if Pc[2] <= 0 or dist2 <= radius * radius:
        return None
    # The silhouette is bounded (an ellipse) when the whole sphere is ahead of the
    # camera plane: its angular radius plus the centre's angle off the axis < 90°.
    alpha0 = math.asin(radius / math.sqrt(dist2))
    if math.acos(min(1.0, Pc[2] / math.sqrt(dist2))) + alpha0 >= 0.5 * math.pi - 1e-3:
        return slice(0, H), slice(0, W)
    dual = dual_conic(camera, Pc, radius)
    bounds = []
    for a in (0, 1):  # the tangent lines x = x0 (a = 0) and y = y0 (a = 1)
        c2, c1, c0 = dual[2][2], -2.0 * dual[a][2], dual[a][a]
        disc = c1 * c1 - 4.0 * c2 * c0
        if not (disc >= 0.0 and c2 != 0.0):
            return slice(0, H), slice(0, W)
        r = math.sqrt(disc)
        lo, hi = sorted(((-c1 - r) / (2 * c2), (-c1 + r) / (2 * c2)))
        bounds.append((lo, hi))
    (x0, x1), (y0, y1) = bounds
    i0, i1 = max(0, math.floor(x0) - margin), min(W, math.ceil(x1) + margin + 1)
    j0, j1 = max(0, math.floor(y0) - margin), min(H, math.ceil(y1) + margin + 1)
    if i0 >= i1 or j0 >= j1:
        return None
    return slice(j0, j1), slice(i0, i1)


def dual_conic(camera: Camera, Pc: NDArray[np.float64], radius: float) -> list[list[float]]:
    """The dual ``C⁻¹ = K Q⁻¹ Kᵀ`` of :func:`sphere_conic`'s ``C = K⁻ᵀ Q K⁻¹``, in
    scalar arithmetic (nested lists): ``Q = Pc Pcᵀ − s I`` with ``s = ‖Pc‖² − r²``
    has ``Q⁻¹ = −(I − Pc Pcᵀ/r²)/s`` (Sherman–Morrison)."""
    p = Pc.tolist()
    s = p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - radius * radius
    Qi = [[((p[i] * p[j]) / (radius * radius) - (i == j)) / s for j in range(3)] for i in range(3)]
    K = camera.K.tolist()
    KQ = [[sum(K[i][k] * Qi[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return [[sum(KQ[i][k] * K[j][k] for k in range(3)) for j in range(3)] for i in range(3)]


def sphere_coverage(camera: Camera, center, radius: float, size) -> NDArray[np.float64]:
    """The fraction of each pixel the sphere covers, (H, W) in [0, 1] (computed in
    the silhouette's bounding box, :func:`sphere_box`; 0 elsewhere)."""
    W, H = _image_size(size)
    return coverage_window(camera, center, radius, (W, H), slice(0, H), slice(0, W))


def coverage_window(
    camera: Camera, center, radius: float, size, rows: slice, cols: slice
) -> NDArray[np.float64]:
    """``sphere_coverage(camera, center, radius, size)[rows, cols]``, computed in that
    window alone (``rows``, ``cols``: slices with explicit ``start`` ≤ ``stop``
    within the image; a loop's metrics look at a window about the threat)."""
    W, H = _image_size(size)
    Pc, radius = _sphere(camera, center, radius)
    for name, window, n in (("rows", rows, H), ("cols", cols, W)):
        ends = (window.start, window.stop) if isinstance(window, slice) else (None, None)
        if not (
            all(isinstance(e, int | np.integer) and not isinstance(e, bool) for e in ends)
            and window.step in (None, 1)
            and 0 <= ends[0] <= ends[1] <= n
        ):
            raise InputError(f"{name} must be a slice a:b with 0 ≤ a ≤ b ≤ {n}, got {window!r}")
    cover = np.zeros((rows.stop - rows.start, cols.stop - cols.start))
    box = _box_at(camera, Pc, radius, W, H, 2)
    if box is None:
        return cover
    j0, j1 = max(box[0].start, rows.start), min(box[0].stop, rows.stop)
    i0, i1 = max(box[1].start, cols.start), min(box[1].stop, cols.stop)
    if j0 < j1 and i0 < i1:
        window = (slice(j0 - rows.start, j1 - rows.start), slice(i0 - cols.start, i1 - cols.start))
        cover[window] = _coverage_at(camera, Pc, radius, (slice(j0, j1), slice(i0, i1)))
    return cover


def _coverage_at(
    camera: Camera, Pc: NDArray[np.float64], radius: float, box
) -> NDArray[np.float64]:
    """The coverage of the pixels of ``box`` (rows, cols slices) by the sphere at
    camera coordinates ``Pc``: each pixel's own, so a sub-box gives a sub-array."""
    dist = float(np.linalg.norm(Pc))
    alpha0 = math.asin(radius / dist)
    rows, cols = box
    ii = np.arange(cols.start, cols.stop, dtype=np.float64)[None, :]
    jj = np.arange(rows.start, rows.stop, dtype=np.float64)[:, None]
    Ki = camera.K_inv
    dx = Ki[0, 0] * ii + Ki[0, 1] * jj + Ki[0, 2]
    dy = Ki[1, 1] * jj + Ki[1, 2]
    norm = np.sqrt(dx * dx + dy * dy + 1.0)
    # np.clip as two ufuncs (the same values, a fraction of np.clip's overhead).
    cosang = np.minimum(np.maximum((dx * Pc[0] + dy * Pc[1] + Pc[2]) / (norm * dist), -1.0), 1.0)
    alpha = np.arccos(cosang)
    # The angular size of a pixel at each ray: 1/(f·s) of the focal length, times
    # cos² of the ray's angle off the axis (the geometric mean of both axes).
    delta = math.sqrt(Ki[0, 0] * Ki[1, 1]) / norm**2
    return np.minimum(np.maximum(0.5 - (alpha - alpha0) / delta, 0.0), 1.0)


def render(
    camera: Camera,
    background: Background,
    threat: NDArray[np.float64],
    radius: float,
    size: tuple[int, int] = (256, 256),
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
    supersample: int = 2,
    threat_level: float = 0.0,
) -> NDArray[np.uint8]:
    """The camera frame (uint8 gray, ``size = (W, H)``): the wall, the black sphere
    of ``radius`` [m] at ``threat`` [m] in front of it, and Gaussian noise of
    ``noise_std`` levels (with ``rng``, see :func:`gaussian_noise`)."""
    W, H, Pc, radius, noise_std, supersample, threat_level = _frame_args(
        camera, threat, radius, size, noise_std, supersample, threat_level
    )
    if rng is not None:
        as_generator("rng", rng)
    wall = _warp_wall(*_wall_plan(camera, background, W, H, supersample))
    box = _box_at(camera, Pc, radius, W, H, 2)
    if noise_std > 0:
        # Noise on the exact image, then one rounding: as a sensor quantises.
        image = wall.astype(np.float64)
        if box is not None:
            image[box] = _with_sphere(image[box], camera, Pc, radius, box, threat_level)
        image += gaussian_noise(image.shape, noise_std, rng)
        return to_uint8(image)
    return _clean_frame(wall, camera, Pc, radius, box, threat_level)


def _frame_args(camera, threat, radius, size, noise_std, supersample, threat_level):
    """:func:`render`'s and :func:`render_async`'s shared arguments, validated:
    ``(W, H, Pc, radius, noise_std, supersample, threat_level)``."""
    W, H = _image_size(size)
    Pc, radius = _sphere(camera, threat, radius)
    noise_std = as_in_range("noise_std", noise_std, 0.0, math.inf, InputError, " levels")
    supersample = as_int("supersample", supersample, 1)
    threat_level = as_in_range("threat_level", threat_level, 0.0, 255.0)
    return W, H, Pc, radius, noise_std, supersample, threat_level


def _wall_plan(camera: Camera, background: Background, W: int, H: int, supersample: int):
    """The arguments of :func:`_warp_wall`: the texture, the homography to the
    ``k``× render, its size, the fill, and the visibility mask's inputs (None when
    every pixel's ray meets the wall ahead)."""
    G = wall_homography(camera, background)
    k = supersample if minifies(G, W, H) else 1
    hidden = None if _all_visible(camera, background, (W, H)) else (camera, background)
    return background.texture, _supersampling(k) @ G, W, H, k, float(background.fill), hidden


def _warp_wall(texture, G, W: int, H: int, k: int, fill: float, hidden) -> NDArray[np.float32]:
    """The wall's levels (float32): the texture warped to the ``k``× render,
    area-averaged to ``W × H``, and ``fill`` where no ray meets the wall ahead
    (OpenCV's and NumPy's work alone: run on the render thread)."""
    import cv2

    big = cv2.warpPerspective(
        texture,
        G,
        (W * k, H * k),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=fill,
    )
    wall = cv2.resize(big, (W, H), interpolation=cv2.INTER_AREA) if k > 1 else big
    if hidden is not None:
        wall = np.where(_wall_visible(*hidden, (W, H)), wall, fill)
    return wall


def _clean_frame(wall, camera, Pc, radius, box, threat_level) -> NDArray[np.uint8]:
    """The noise-free frame of the wall's levels ``wall``: rounded to levels as they
    are, and only the sphere's box blended (in double precision): the same levels."""
    frame = to_uint8(wall)
    if box is not None:
        frame[box] = to_uint8(
            _with_sphere(wall[box].astype(np.float64), camera, Pc, radius, box, threat_level)
        )
    return frame


_POOL: tuple[int, object] | None = None


def _render_pool():
    """The process's render thread (one worker; a forked child makes its own)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        from concurrent.futures import ThreadPoolExecutor

        _POOL = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="conic-planner-render"))
    return _POOL[1]


class RenderJob:
    """A frame from :func:`render_async`: the wall's warp and the noise's draws run
    on the render thread (or at once); :meth:`result` waits for them, then blends the
    sphere in and adds the noise.

    Attributes (after :meth:`result`): ``wait_s``, how long it waited; ``thread_s``,
    the render thread's time on the frame (0 when rendered at once); ``finish_s``,
    the time of the blend and the noise's addition [s].
    """

    def __init__(self, work, finish, threaded: bool) -> None:
        self._finish = finish
        self._value = None
        self.wait_s = self.thread_s = self.finish_s = 0.0
        if threaded:
            self._future = _render_pool().submit(work)
            # Yield Python's lock: the render thread takes it to its first OpenCV call
            # now, not when this thread next blocks.
            time.sleep(0)
            self._done = None
        else:
            self._future, self._done = None, work()

    @property
    def finished(self) -> bool:
        """Whether :meth:`result` has run (its times are then set)."""
        return self._value is not None

    def result(self) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """``(clean, noisy)``: the frame without and with the sensor noise (uint8;
        the same array when there is no noise)."""
        if self._value is None:
            if self._done is None:
                t = time.perf_counter()
                self._done = self._future.result()
                self.wait_s = time.perf_counter() - t
            wall, noise, elapsed = self._done
            self.thread_s = elapsed if self._future is not None else 0.0
            t = time.perf_counter()
            self._value = self._finish(wall, noise)
            self.finish_s = time.perf_counter() - t
        return self._value


def render_async(
    camera: Camera,
    background: Background,
    threat: NDArray[np.float64],
    radius: float,
    size: tuple[int, int] = (256, 256),
    noise_std: float = 0.0,
    seed: int | None = None,
    supersample: int = 2,
    threat_level: float = 0.0,
    thread: bool = True,
) -> RenderJob:
    """:func:`render`'s noise-free frame and that frame with :func:`sensor_noise`
    (seeded by ``seed``, see :func:`noise_seed`; None: a fresh unseeded draw),
    started on the process's render thread so that the caller's work overlaps it
    (OpenCV's warp and draws run without Python's lock); ``thread=False`` renders at
    once. The frames are those of :func:`render` and :func:`sensor_noise`, bit for
    bit."""
    import cv2

    W, H, Pc, radius, noise_std, supersample, threat_level = _frame_args(
        camera, threat, radius, size, noise_std, supersample, threat_level
    )
    threaded = as_bool("thread", thread)
    if noise_std > 0.0:
        if seed is None:
            seed = noise_seed(np.random.default_rng())
        seed = _checked_seed(seed)
    plan = _wall_plan(camera, background, W, H, supersample)
    box = _box_at(camera, Pc, radius, W, H, 2)

    def work():
        t = time.perf_counter()
        wall = _warp_wall(*plan)
        noise = _seeded_draw((H, W), noise_std, seed) if noise_std > 0.0 else None
        return wall, noise, time.perf_counter() - t

    def finish(wall, noise):
        clean = _clean_frame(wall, camera, Pc, radius, box, threat_level)
        return clean, (clean if noise is None else cv2.add(clean, noise, dtype=cv2.CV_8U))

    return RenderJob(work, finish, threaded)


@functools.cache
def _supersampling(k: int) -> NDArray[np.float64]:
    """``S``: image pixels to the pixels of the ``k``× render whose k × k blocks
    average to them (read-only)."""
    S = (
        np.diag([k, k, 1.0])
        @ np.array([[1, 0, 0.5 * (k - 1) / k], [0, 1, 0.5 * (k - 1) / k], [0, 0, 1.0]])
        if k > 1
        else np.eye(3)
    )
    S.setflags(write=False)
    return S


def _with_sphere(wall, camera, Pc, radius, box, threat_level) -> NDArray[np.float64]:
    """The pixels of ``box`` (the wall's levels ``wall``) with the sphere at camera
    coordinates ``Pc`` blended in by its coverage (:func:`_coverage_at`)."""
    cover = _coverage_at(camera, Pc, radius, box)
    return wall * (1.0 - cover) + threat_level * cover


def to_uint8(image: NDArray) -> NDArray[np.uint8]:
    """``image`` rounded to the nearest level (halves to even) and saturated to
    0–255, as uint8: float32 by OpenCV (its ``saturate_cast`` rounds the same
    way, at a fraction of the cost), other types by NumPy."""
    if image.dtype == np.float32:
        import cv2

        return cv2.add(image, 0.0, dtype=cv2.CV_8U)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def gaussian_noise(
    shape, std: float, rng: np.random.Generator | None = None
) -> NDArray[np.float32]:
    """I.i.d. Gaussian samples of mean 0 and standard deviation ``std`` (float32,
    ``shape``), drawn by OpenCV's ``cv2.randn`` with its generator seeded from
    ``rng`` (one draw of ``rng`` per call): the same ``rng`` state gives the same
    noise, at a fraction of the cost of NumPy's ``standard_normal`` for a frame.

    OpenCV's generator is per thread, so threads do not share a stream; its seed
    is set on every call (code of the caller's thread that relies on
    ``cv2.theRNG`` sees it changed).
    """

    if not isinstance(shape, (tuple, list)):
        raise InputError(f"shape must be a tuple of sizes, got {shape!r}")
    shape = tuple(as_int("each size of shape", v) for v in shape)
    std = as_in_range("the noise's std", std, 0.0, math.inf, InputError, " levels")
    gen = as_generator("rng", rng, allow_none=True)
    return _draw(shape, std, gen)


def noise_seed(rng: np.random.Generator) -> int:
    """The one draw of ``rng`` that seeds a frame's noise (:func:`gaussian_noise`,
    :func:`sensor_noise`): an integer in [0, 2³¹ − 1)."""
    return int(as_generator("rng", rng).integers(0, 2**31 - 1))


def _draw(shape: tuple[int, ...], std: float, gen: np.random.Generator) -> NDArray[np.float32]:
    """:func:`gaussian_noise` of validated arguments."""
    return _seeded_draw(shape, std, noise_seed(gen))


def _checked_seed(seed) -> int:
    """``seed`` as a noise seed (a whole number in [0, 2³¹), OpenCV's), or raise."""
    seed = as_int("seed", seed, 0)
    if seed >= 2**31:
        raise InputError(f"seed must be below 2³¹ (OpenCV's seed), got {seed}")
    return seed


def _seeded_draw(shape: tuple[int, ...], std: float, seed: int) -> NDArray[np.float32]:
    """:func:`_draw` with OpenCV's generator (this thread's) seeded by ``seed``."""
    import cv2

    # One flat channel: OpenCV reads a trailing axis of ≤ 4 as channels and a scalar
    # std as (std, 0, 0, 0), which would leave all but the first channel clean.
    out = np.empty(math.prod(shape), np.float32)
    cv2.setRNGSeed(seed)
    if out.size:
        cv2.randn(out, 0.0, std)
    return out.reshape(shape)


def sensor_noise(
    frame: NDArray[np.uint8],
    std: float,
    rng: np.random.Generator | None = None,
    seed: int | None = None,
) -> NDArray[np.uint8]:
    """``frame`` (uint8) plus :func:`gaussian_noise` of ``std`` levels, rounded to
    the nearest level and saturated to 0–255 (uint8, a new array); ``frame``
    itself when ``std`` is 0.

    ``seed`` (from :func:`noise_seed`) seeds the noise instead of a draw of ``rng``:
    the loop draws it in turn with the run's other draws, and adds the noise on its
    render thread."""
    import cv2

    if not (isinstance(frame, np.ndarray) and frame.dtype == np.uint8):
        kind = frame.dtype if isinstance(frame, np.ndarray) else type(frame).__name__
        raise InputError(f"the frame must be a uint8 array, got {kind}")
    std = as_in_range("the noise's std", std, 0.0, math.inf, InputError, " levels")
    if rng is not None:
        as_generator("rng", rng)
    if seed is not None:
        seed = _checked_seed(seed)
    if std == 0.0 or frame.size == 0:
        return frame
    if seed is None:
        seed = noise_seed(as_generator("rng", rng, allow_none=True))
    return cv2.add(frame, _seeded_draw(frame.shape, std, seed), dtype=cv2.CV_8U)


#: Texture area (in texture pixels) above which one image pixel is supersampled:
#: below 2 (1.4 texture pixels across) bilinear sampling already averages the
#: texels a pixel covers, and the 2× render costs four times the warp.
MINIFY_AREA = 2.0


def wall_depth(camera: Camera, background: Background, size) -> NDArray[np.float64]:
    """The depth image of the wall [m along the optical axis], (H, W): for pixel x
    with ray ``d = Rᵀ K⁻¹ [x, 1]`` (unit depth), ``(Z_wall − c_z)/d_z``; NaN where
    the ray does not meet the wall ahead (what a depth camera reports as no depth)."""
    _checked(camera, background)
    W, H = _image_size(size)
    dz = _ray_dz(camera, (W, H))
    ahead = background.distance - camera.position[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = ahead / dz
    return np.where((dz * ahead > 0) & (np.abs(dz) > 1e-12), depth, np.nan)


def minifies(G: NDArray[np.float64], W: int, H: int) -> bool:
    """Whether some image pixel covers more than :data:`MINIFY_AREA` texture pixels
    (so that bilinear sampling alone would alias). The area scale of ``G⁻¹`` is
    ``|det G⁻¹| / w³`` with w affine in the pixel, so the image's corners bound it;
    a wall edge in view (w changing sign) counts as minifying."""
    # G⁻¹ = adj(G)/det G: its third row from the cofactors of G's third column, in
    # scalar arithmetic (NumPy's inverse costs more than the rest of this test).
    (g00, g01, g02), (g10, g11, g12), (g20, g21, g22) = G.tolist()
    c0, c1, c2 = g10 * g21 - g11 * g20, g01 * g20 - g00 * g21, g00 * g11 - g01 * g10
    det_G = g02 * c0 + g12 * c1 + g22 * c2
    if det_G == 0.0 or not math.isfinite(det_G):
        return True
    det = 1.0 / abs(det_G)
    ws = [(c0 * i + c1 * j + c2) / det_G for i in (0, W - 1) for j in (0, H - 1)]
    if min(ws) * max(ws) <= 0.0:
        return True
    return max(det / abs(w) ** 3 for w in ws) > MINIFY_AREA


def _all_visible(camera: Camera, background: Background, size) -> bool:
    """Whether every pixel's ray meets the wall ahead (the ray's world Z is linear
    in the pixel, so the four corners decide)."""
    W, H = size
    r = (camera.R.T @ camera.K_inv)[2]
    ahead = background.distance - camera.position[2]
    corners = [r[0] * i + r[1] * j + r[2] for i in (0, W - 1) for j in (0, H - 1)]
    return all(dz * ahead > 0 and abs(dz) > 1e-12 for dz in corners)
