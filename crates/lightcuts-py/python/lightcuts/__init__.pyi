"""Type stubs of :mod:`lightcuts` (the docstrings are in ``__init__.py``)."""

from os import PathLike
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._lightcuts import (
    CacheError as CacheError,
    Cancelled as Cancelled,
    ImageError as ImageError,
    LightcutsError as LightcutsError,
    ParameterError as ParameterError,
    RenderIOError as RenderIOError,
    SceneError as SceneError,
)

__version__: str
METHODS: Tuple[str, ...]
SETTINGS: Tuple[str, ...]
CACHE_FILE: str

_Path = Union[str, PathLike[str]]
ProgressArg = Union[None, bool, str, Callable[[str, int, int], object]]
Setting = Union[int, float, bool, None]

def cache_file(cache: _Path) -> str: ...

class Image:
    rgb: npt.NDArray[np.float32]
    cut_size: npt.NDArray[np.float32]
    stats: dict
    ran: List[str]
    def __init__(
        self, rgb: np.ndarray, cut_size: np.ndarray, stats: dict, ran: Optional[List[str]] = None
    ) -> None: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    def write(self, path: _Path, exposure: float = 0.0) -> None: ...

def write_image(path: _Path, image: Union[Image, np.ndarray], exposure: float = 0.0) -> None: ...

class Session:
    scene: str
    defaults: Dict[str, Setting]
    threads: Optional[int]
    def __init__(
        self,
        scene: _Path,
        *,
        cache: Optional[_Path] = None,
        threads: Optional[int] = None,
        allow_missing_assets: bool = False,
        **settings: Setting,
    ) -> None: ...
    @property
    def sockets(self) -> Dict[str, List[str]]: ...
    @property
    def materials(self) -> Dict[str, Tuple[float, float, float]]: ...
    @property
    def name(self) -> str: ...
    @property
    def cache(self) -> Optional[str]: ...
    def set_cache(self, cache: Optional[_Path]) -> None: ...
    def keep_results(self, n: int) -> None: ...
    def resolved_size(self, method: Optional[str] = None, **settings: Setting) -> Tuple[int, int]: ...
    def render(
        self,
        method: Optional[str] = None,
        *,
        sockets: Optional[Mapping[str, str]] = None,
        kd: Optional[Mapping[str, Sequence[float]]] = None,
        progress: ProgressArg = None,
        **settings: Setting,
    ) -> Image: ...
    def precompute(
        self,
        cache: _Path,
        *,
        kd: Optional[Mapping[str, Sequence[float]]] = None,
        progress: ProgressArg = None,
        use: bool = True,
        **settings: Setting,
    ) -> dict: ...
