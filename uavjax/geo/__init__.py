"""Real mission data: PROJ frames, GeoTIFF terrain, GeoJSON zones (the optional ``geo`` extra).

The core (jax, numpy, optax, matplotlib) never imports this package's third-party
dependencies at import time: each is imported inside the function that needs it through
:func:`require`, which turns a missing package into one line saying what to install.

* :mod:`uavjax.geo.frame`: the local metric frame, a transverse Mercator centred on the
  scenario's origin (pyproj), forward and inverse.
* :mod:`uavjax.geo.raster`: GeoTIFF elevation (rasterio) reprojected to that frame as a
  :class:`~uavjax.terrain.GridTerrain`.
* :mod:`uavjax.geo.zones`: no-fly zones from GeoJSON (shapely): circles and polygons.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["GeoError", "MissingGeoPackage", "require", "cut"]


def cut(text: str, limit: int = 160) -> str:
    """``text`` shortened to ``limit`` characters (with ``...``), for one-line messages that
    quote the user's input or a library's error."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


class GeoError(ValueError):
    """Bad geographic input; the message is one line naming the file or field."""


class MissingGeoPackage(GeoError):
    """A geo feature was used without the optional ``geo`` packages installed (a
    :class:`GeoError`, so every caller that reports bad input reports this in one line too)."""


def require(module: str, feature: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingGeoPackage` with one line naming ``feature``."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        top = module.split(".")[0]
        raise MissingGeoPackage(
            f"{feature} needs the optional package {top!r}, which is not installed: "
            f"pip install 'uavjax[geo]' (or pip install {top})"
        ) from e
