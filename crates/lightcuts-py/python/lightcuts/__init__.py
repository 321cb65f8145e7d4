"""lightcuts: many-lights rendering from Python.

A :class:`Session` keeps one scene loaded and prepared between renders
(the scene, its Embree BVH, lights, light trees and an opened Precomputed
MDLC cache), so a script that renders many variations of one room pays for
loading once::

    import lightcuts
    s = lightcuts.Session("builtin:cornell-sockets", width=64, height=48)
    s.sockets                       # {"short": ["empty", ...], "tall": [...]}
    img = s.render(method="mdlc", spp=4, sockets={"tall": "..."})
    img.rgb                         # numpy float32 (H, W, 3), linear
    lightcuts.write_image("out.exr", img)

Errors raise :class:`LightcutsError` subclasses carrying the renderer's
messages. Renders run with the GIL released; Ctrl-C cancels them
(``KeyboardInterrupt``, no partial image). Scale-out over a Ray cluster is
in :mod:`lightcuts.distributed`.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _lightcuts
from ._lightcuts import (
    CacheError,
    Cancelled,
    ImageError,
    LightcutsError,
    ParameterError,
    RenderIOError,
    SceneError,
)

__version__ = _lightcuts.__version__

__all__ = [
    "Session",
    "Image",
    "write_image",
    "METHODS",
    "SETTINGS",
    "LightcutsError",
    "SceneError",
    "CacheError",
    "ParameterError",
    "RenderIOError",
    "ImageError",
    "Cancelled",
]

#: The rendering methods (``lightcuts render --method``).
METHODS = ("brute", "lightcuts", "mdlc", "hybrid", "pmdlc")

#: Render settings accepted as keywords (the CLI's flags of the same names;
#: ``None`` takes the scene's ``[render]`` value, else the default).
SETTINGS = (
    "width",
    "height",
    "spp",
    "indirect",
    "error",
    "max_cut",
    "seed",
    "area_samples",
    "clamp",
    "env_lights",
    "specular_depth",
    "fast_rays",
    "no_clamp_compensation",
)

#: Name of the cache file inside a cache directory (as the CLI's ``--cache DIR``).
CACHE_FILE = "precomputed.lcpc"

ProgressArg = Union[None, bool, str, Callable[[str, int, int], object]]


def cache_file(cache: Union[str, os.PathLike]) -> str:
    """The cache file of ``cache``: a ``.lcpc`` file itself, else ``cache/precomputed.lcpc``."""
    cache = os.fspath(cache)
    return cache if cache.endswith(".lcpc") else os.path.join(cache, CACHE_FILE)


def _settings_json(settings: Mapping[str, object]) -> str:
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise TypeError(f"unknown setting(s) {', '.join(unknown)} (known: {', '.join(SETTINGS)})")
    out = {k: settings.get(k) for k in SETTINGS}
    out["fast_rays"] = bool(out["fast_rays"])
    out["no_clamp_compensation"] = bool(out["no_clamp_compensation"])
    return json.dumps(out)


def _kd_list(kd: Optional[Mapping[str, Sequence[float]]]) -> List[Tuple[str, Tuple[float, float, float]]]:
    out = []
    for name, rgb in (kd or {}).items():
        rgb = tuple(float(x) for x in rgb)
        if len(rgb) != 3:
            raise ParameterError(f"invalid parameter: material `{name}`: kd needs 3 values, got {len(rgb)}")
        out.append((str(name), rgb))
    return out


class _Tqdm:
    """Progress as tqdm bars, one per stage (text lines on stderr without tqdm)."""

    def __init__(self) -> None:
        try:
            from tqdm import tqdm  # type: ignore

            self._tqdm = tqdm
        except ImportError:
            self._tqdm = None
        self._bars: Dict[str, object] = {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self._tqdm is None:
            print(f"\r{stage}: {done}/{total}", end="\n" if done >= total else "", file=sys.stderr, flush=True)
            return
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = self._tqdm(total=total, desc=stage, leave=False)
        bar.total = total  # type: ignore[attr-defined]
        bar.n = done  # type: ignore[attr-defined]
        bar.refresh()  # type: ignore[attr-defined]

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()  # type: ignore[attr-defined]


def _progress(progress: ProgressArg):
    if progress is None or progress is False:
        return None
    if progress is True or progress == "tqdm":
        return _Tqdm()
    if callable(progress):
        return progress
    raise TypeError("progress must be a callable(stage, done, total), True or 'tqdm'")


class Image:
    """One render: the linear RGB image, the cut-size AOV and the statistics.

    Attributes:
        rgb: numpy float32 array (height, width, 3), linear RGB, rows from the top.
        cut_size: numpy float32 array (height, width): each pixel's mean cut size.
        stats: the ``lightcuts render --stats`` report as a dict.
        ran: the session stages this render ran (``"Fill"``, ``"Accel"``, ..., ``"Pixels"``).
    """

    __slots__ = ("rgb", "cut_size", "stats", "ran")

    def __init__(self, rgb: np.ndarray, cut_size: np.ndarray, stats: dict, ran: Optional[List[str]] = None):
        self.rgb = rgb
        self.cut_size = cut_size
        self.stats = stats
        self.ran = list(ran or [])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    def write(self, path: Union[str, os.PathLike], exposure: float = 0.0) -> None:
        """Write the image: ``.exr`` (with a ``cut_size`` layer) or ``.png`` (exposure in stops)."""
        write_image(path, self, exposure=exposure)

    def __repr__(self) -> str:
        return f"<lightcuts.Image {self.width}x{self.height} method={self.stats.get('method')}>"


def write_image(path: Union[str, os.PathLike], image: Union[Image, np.ndarray], exposure: float = 0.0) -> None:
    """Write ``image`` (an :class:`Image` or a float array (H, W, 3)) to ``path``.

    The format follows the extension: ``.exr`` (linear, with the ``cut_size``
    layer of an :class:`Image`) or ``.png`` (sRGB, ``exposure`` in stops).
    The file is written atomically.
    """
    cut = None
    if isinstance(image, Image):
        rgb, cut = image.rgb, image.cut_size
    else:
        rgb = np.asarray(image)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ParameterError(f"invalid parameter: an image is (height, width, 3), got {rgb.shape}")
    h, w = rgb.shape[:2]
    rgb_bytes = np.ascontiguousarray(rgb, dtype="<f4").tobytes()
    cut_bytes = None if cut is None else np.ascontiguousarray(cut, dtype="<f4").tobytes()
    _lightcuts.write_image(os.fspath(path), w, h, rgb_bytes, cut_bytes, float(exposure))


class Session:
    """One scene kept loaded and prepared between renders.

    Args:
        scene: a scene file (TOML, pbrt-v4, glTF, OBJ, PLY) or a built-in
            scene, ``"builtin:cornell-box"`` or ``"builtin:cornell-sockets"``.
        cache: a Precomputed MDLC cache (a directory holding
            ``precomputed.lcpc``, or the ``.lcpc`` file) for ``method="pmdlc"``.
        threads: worker threads of each render (default: every core; the
            image does not depend on it).
        allow_missing_assets: load the scene even when textures, environment
            images or MTL libraries it names are missing or unreadable (each
            becomes a warning and the plain colour is used); by default such a
            scene raises SceneError naming the first file.
        **settings: defaults for every render (see :data:`SETTINGS`),
            e.g. ``width=683, height=384, spp=8``.

    Raises:
        SceneError, RenderIOError: the scene cannot be loaded.
    """

    def __init__(
        self,
        scene: Union[str, os.PathLike],
        *,
        cache: Optional[Union[str, os.PathLike]] = None,
        threads: Optional[int] = None,
        allow_missing_assets: bool = False,
        **settings: object,
    ) -> None:
        _settings_json(settings)  # reject unknown names now
        self.scene = os.fspath(scene)
        self.defaults: Dict[str, object] = dict(settings)
        self.threads = threads
        self._native = _lightcuts.NativeSession(self.scene, allow_missing_assets)
        if cache is not None:
            self.set_cache(cache)

    @property
    def sockets(self) -> Dict[str, List[str]]:
        """Every socket with its variants' names (``"empty"`` first)."""
        return {name: list(variants) for name, variants in self._native.sockets()}

    @property
    def materials(self) -> Dict[str, Tuple[float, float, float]]:
        """The scene's materials by name with their diffuse reflectance as loaded."""
        return {name: tuple(rgb) for name, rgb in self._native.materials()}

    @property
    def name(self) -> str:
        """The scene's name."""
        return self._native.scene_name()

    @property
    def cache(self) -> Optional[str]:
        """The cache file ``method="pmdlc"`` renders from, if any."""
        p = self._native.cache_path()
        return None if p is None else os.fspath(p)

    def set_cache(self, cache: Optional[Union[str, os.PathLike]]) -> None:
        """Render ``method="pmdlc"`` from ``cache`` (a directory or ``.lcpc`` file; ``None``: none)."""
        self._native.set_cache(None if cache is None else cache_file(cache))

    def keep_results(self, n: int) -> None:
        """Keep the latest ``n`` renders (default 0) and answer an identical later request
        (same method, settings, sockets and colours) with its kept image at once: the same
        pixels bit for bit, ``Image.ran`` empty and ``Image.stats["reused"]`` true. A new
        cache (``set_cache``) forgets them."""
        self._native.keep_results(int(n))

    def _merged(self, settings: Mapping[str, object]) -> Dict[str, object]:
        merged = dict(self.defaults)
        merged.update({k: v for k, v in settings.items() if v is not None})
        return merged

    def resolved_size(self, method: Optional[str] = None, **settings: object) -> Tuple[int, int]:
        """The (width, height) a render with these settings would have."""
        r = json.loads(self._native.resolve(method, _settings_json(self._merged(settings))))
        return int(r["width"]), int(r["height"])

    def render(
        self,
        method: Optional[str] = None,
        *,
        sockets: Optional[Mapping[str, str]] = None,
        kd: Optional[Mapping[str, Sequence[float]]] = None,
        progress: ProgressArg = None,
        **settings: object,
    ) -> Image:
        """Render one image.

        Args:
            method: ``"brute"``, ``"lightcuts"``, ``"mdlc"``, ``"hybrid"`` or
                ``"pmdlc"`` (needs a cache); ``None``: the scene's method, else mdlc.
            sockets: ``{socket: variant}``; sockets not named stay empty.
            kd: ``{material: (r, g, b)}`` diffuse reflectances (0..1) on top of the scene as loaded.
            progress: a callable ``(stage, done, total)``, or ``True``/``"tqdm"`` for progress bars.
            **settings: this render's settings (see :data:`SETTINGS`), over the session's defaults.

        The whole state is given each time; the session redoes only what
        changed since the last render (see ``Image.ran``). The GIL is released
        meanwhile; Ctrl-C cancels the render (``KeyboardInterrupt``).

        Raises:
            ParameterError: unknown method, socket, variant or material; a setting out of range.
            CacheError: the cache is missing, corrupt or made for another scene, view or settings.
        """
        cb = _progress(progress)
        try:
            rgb, cut, w, h, report, ran = self._native.render(
                method,
                _settings_json(self._merged(settings)),
                [(str(k), str(v)) for k, v in (sockets or {}).items()],
                _kd_list(kd),
                cb,
                self.threads,
            )
        finally:
            if isinstance(cb, _Tqdm):
                cb.close()
        rgb_a = np.frombuffer(rgb, dtype="<f4").reshape(h, w, 3).astype(np.float32)
        cut_a = np.frombuffer(cut, dtype="<f4").reshape(h, w).astype(np.float32)
        return Image(rgb_a, cut_a, json.loads(report), ran)

    def precompute(
        self,
        cache: Union[str, os.PathLike],
        *,
        kd: Optional[Mapping[str, Sequence[float]]] = None,
        progress: ProgressArg = None,
        use: bool = True,
        **settings: object,
    ) -> dict:
        """Precomputed MDLC's stages (a)-(c) for the session's view and settings.

        Writes ``cache`` (a directory, created if needed, holding
        ``precomputed.lcpc``; or a ``.lcpc`` file) atomically, and (``use``)
        makes later ``render(method="pmdlc")`` calls render from it. The
        renders must use the same size and settings. Returns the
        precomputation's statistics.
        """
        path = cache_file(cache)
        parent = os.path.dirname(path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        cb = _progress(progress)
        try:
            st = self._native.precompute(
                path, None, _settings_json(self._merged(settings)), _kd_list(kd), cb, self.threads
            )
        finally:
            if isinstance(cb, _Tqdm):
                cb.close()
        if use:
            self.set_cache(path)
        return json.loads(st)

    def __repr__(self) -> str:
        return f"<lightcuts.Session {self.scene!r}>"
