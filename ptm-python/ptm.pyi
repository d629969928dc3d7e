"""ptm: Polynomial Texture Maps and RTI as numpy arrays.

Read every format the ptm crates read (``open``), get the data as arrays, relight with every
effect (``Map.render``), write effects in Python (``@effect``) and fit maps to photographs
(``fit``). Every failure raises a subclass of ``PtmError`` carrying the Rust message, which
names the file, the line or byte offset and the problem.
"""

import os
from typing import Any, Callable, Literal, Optional, Sequence, Tuple, TypedDict, TypeVar, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_Light = Union[Tuple[float, float], Tuple[float, float, float], Sequence[float], npt.NDArray[Any]]
_Region = Tuple[int, int, int, int]
_ParamValue = Union[float, int, bool, str, Tuple[int, int, int]]

class PtmError(Exception):
    """The base of every error raised by ptm."""

class ReadError(PtmError):
    """A file could not be read: the message names the file, the line or byte offset and the problem."""

class WriteError(PtmError):
    """A map could not be written: the message names the file and why."""

class EffectError(PtmError):
    """An effect could not be chosen, configured or rendered (unknown name, parameter out of range, …)."""

class PluginError(PtmError):
    """An effect plugin library could not be loaded or registered."""

class FitError(PtmError):
    """Photographs and lights could not be fitted (light file line, image, …)."""

class ModelError(PtmError):
    """Arrays that do not make a valid map (sizes, basis, layout)."""

class ParamDescriptor(TypedDict, total=False):
    """A parameter of an effect as ``effects()`` lists it (min/max/step/options by kind)."""

    name: str
    label: str
    description: str
    kind: Literal["float", "int", "bool", "choice", "colour", "path"]
    default: _ParamValue
    min: float
    max: float
    step: float
    options: list[str]

class EffectDescriptor(TypedDict):
    """An effect as ``effects()`` lists it."""

    name: str
    label: str
    description: str
    follows_light: bool
    pointwise: bool
    params: list[ParamDescriptor]

class Summary(TypedDict):
    """The error over a group of photographs."""

    images: int
    rmse: float
    psnr: float

class ImageQuality(TypedDict):
    """The error of one photograph."""

    name: str
    held_out: bool
    rmse: float
    psnr: float

class FitReport(TypedDict):
    """The quality report of ``fit``: RMSE and PSNR (dB) on the 0..255 scale."""

    condition: float
    warnings: list[str]
    images: list[ImageQuality]
    fitted: Optional[Summary]
    held_out: Optional[Summary]

class Map:
    """A relightable image: per-pixel reflectance functions, kept as the file's quantised bytes.

    Made by ``open``, ``from_coefficients`` or ``fit``.
    """

    @property
    def width(self) -> int:
        """Pixels per row."""
    @property
    def height(self) -> int:
        """Rows."""
    @property
    def basis(self) -> str:
        """The basis: "ptm", or "hsh1" to "hsh4"."""
    @property
    def layout(self) -> Literal["LRGB", "RGB", "LUM"]:
        """The colour layout."""
    @property
    def terms(self) -> int:
        """Coefficients per colour channel (6 for PTM, order² for HSH)."""
    @property
    def channels(self) -> int:
        """Coefficient channels: 3 for RGB, 1 for LRGB and LUM."""
    @property
    def scale(self) -> list[float]:
        """The per-term scale, as the file stores it."""
    @property
    def bias(self) -> list[float]:
        """The per-term bias, as the file stores it."""
    @property
    def quantisation(self) -> Literal["ptm", "unit"]:
        """How bytes become values: "ptm" (byte − bias)·scale, "unit" (byte/255·scale + bias)·255."""
    @property
    def format(self) -> str:
        """The format it was read from (e.g. "PTM_FORMAT_LRGB"; "numpy" for built maps)."""
    @property
    def fit_report(self) -> Optional[FitReport]:
        """The fit's quality report for maps made by ``fit`` (None otherwise)."""
    def coefficients(self) -> npt.NDArray[np.float32]:
        """Coefficient values on the 0..255 scale, (height, width, channels, terms)."""
    def planes(self) -> npt.NDArray[np.uint8]:
        """The stored bytes, (channels · terms, height, width), read-only: the first call copies
        them once into an array the Map keeps, every call returns a view of it (shared memory)."""
    def albedo(self) -> Optional[npt.NDArray[np.uint8]]:
        """The per-pixel colour of an LRGB map, (height, width, 3); None otherwise."""
    def normals(self) -> npt.NDArray[np.float32]:
        """Unit surface normals, (height, width, 3): x right, y up, z towards the viewer."""
    def save(self, path: _Path, format: str = "LRGB", jpeg_quality: int = 90) -> None:
        """Writes the map in a writer's format ("LRGB", "RGB", "JPEG_LRGB", "JPEG_RGB", "rti", "hsh", "relight")."""
    def render(
        self,
        light: Optional[_Light] = None,
        effect: str = "directional",
        region: Optional[_Region] = None,
        step: int = 1,
        **params: _ParamValue,
    ) -> npt.NDArray[np.uint8]:
        """Relights the map: RGBA uint8 (rows, columns, 4), the same pixels as ``ptm render``; GIL released."""
    def render_many(
        self,
        lights: Union[Sequence[_Light], npt.NDArray[Any]],
        effect: str = "directional",
        region: Optional[_Region] = None,
        step: int = 1,
        **params: _ParamValue,
    ) -> npt.NDArray[np.uint8]:
        """One frame per light, (lights, rows, columns, 4); the effect is prepared once."""
    def evaluate(self, x: int, y: int, light: _Light) -> Tuple[float, float, float]:
        """The relit colour of pixel (x, y) by the reference formula, unclamped, 0..255 scale."""
    def _render_timed(
        self,
        light: Optional[_Light] = None,
        effect: str = "directional",
        region: Optional[_Region] = None,
        step: int = 1,
        **params: _ParamValue,
    ) -> Tuple[npt.NDArray[np.uint8], float]:
        """``render`` and the seconds it spent in Rust, for the overhead benchmark; not API."""

class Frame:
    """What an effect written in Python gets for each frame."""

    @property
    def light(self) -> Tuple[float, float, float]:
        """(lu, lv, lw): lu right, lv up, lw towards the viewer; unit length."""
    @property
    def params(self) -> dict[str, _ParamValue]:
        """Every parameter's value by name."""
    @property
    def region(self) -> Tuple[int, int, int, int, int]:
        """(x, y, width, height, step): output pixel (i, j) shows map pixel (x + i·step, y + j·step)."""
    @property
    def shape(self) -> Tuple[int, int]:
        """(rows, columns) of the output."""
    @property
    def map(self) -> Map:
        """The whole map."""
    def coefficients(self) -> npt.NDArray[np.float32]:
        """Coefficient values over the region, (rows, columns, channels, terms)."""
    def normals(self) -> npt.NDArray[np.float32]:
        """Unit normals over the region, (rows, columns, 3)."""
    def albedo(self) -> Optional[npt.NDArray[np.uint8]]:
        """LRGB colour over the region, (rows, columns, 3); None for RGB and LUM maps."""
    def relit(self) -> npt.NDArray[np.float32]:
        """The map under this frame's light by the reference formula, (rows, columns, 3), unclamped."""

class Param:
    """A control of an effect written in Python; its value reaches the function as ``frame.params[name]``."""

    @staticmethod
    def float(
        name: str,
        min: float,
        max: float,
        default: float,
        step: Optional[float] = None,
        label: Optional[str] = None,
        description: str = "",
    ) -> "Param":
        """A real number in min..=max; sliders move by ``step`` (default (max − min) / 100)."""
    @staticmethod
    def int(name: str, min: int, max: int, default: int, label: Optional[str] = None, description: str = "") -> "Param":
        """A whole number in min..=max."""
    @staticmethod
    def bool(name: str, default: bool = False, label: Optional[str] = None, description: str = "") -> "Param":
        """On or off."""
    @staticmethod
    def choice(
        name: str, options: Sequence[str], default: Optional[str] = None, label: Optional[str] = None, description: str = ""
    ) -> "Param":
        """One of ``options``; ``default`` is an option (the first by default)."""
    @staticmethod
    def colour(
        name: str, default: Tuple[int, int, int] = (255, 255, 255), label: Optional[str] = None, description: str = ""
    ) -> "Param":
        """An sRGB colour, (r, g, b) bytes."""
    @staticmethod
    def path(name: str, label: Optional[str] = None, description: str = "") -> "Param":
        """A file path (empty by default)."""
    @property
    def name(self) -> str:
        """The name: the key of ``frame.params`` and of ``Map.render``'s keyword arguments."""
    def describe(self) -> ParamDescriptor:
        """The descriptor as ``effects()`` lists it."""

_F = TypeVar("_F", bound=Callable[[Frame], npt.ArrayLike])

def open(path: _Path) -> Map:
    """Opens a map; the reader is chosen by the file's header. Raises ReadError."""

def from_coefficients(
    coefficients: npt.ArrayLike,
    basis: str = "ptm",
    layout: Optional[Literal["LRGB", "RGB", "LUM"]] = None,
    albedo: Optional[npt.ArrayLike] = None,
) -> Map:
    """Builds a map from float coefficients (height, width, channels, terms) on the 0..255 scale."""

def light(light: _Light) -> Tuple[float, float, float]:
    """(lu, lv, lw) of a light given as (lu, lv) or (x, y, z), as the renderers use it."""

def effects() -> list[EffectDescriptor]:
    """Every effect (built in, plugin, Python) with its parameter descriptors."""

def load_plugin(path: _Path) -> list[str]:
    """Loads an effect plugin library and registers its effects; returns their names."""

def effect(
    name: str,
    *,
    params: Sequence[Param] = (),
    label: Optional[str] = None,
    description: str = "",
    follows_light: bool = True,
) -> Callable[[_F], _F]:
    """Registers the decorated function (Frame → array (rows, columns[, 3 or 4])) as an effect."""

def fit(
    photos: Union[npt.ArrayLike, Sequence[_Path], _Path],
    lights: Optional[npt.ArrayLike] = None,
    *,
    basis: str = "ptm",
    layout: Literal["LRGB", "RGB"] = "LRGB",
    held_out: Sequence[int] = (),
    rounding: Literal["lattice", "nearest"] = "lattice",
    report: bool = True,
) -> Map:
    """Fits a map to photographs (N, H, W, 3) uint8 under lights (N, 3), image paths, or a light file."""

def read_lights(path: _Path) -> Tuple[list[str], npt.NDArray[np.float64]]:
    """Reads a light file: the image paths and the unit directions (N, 3)."""
