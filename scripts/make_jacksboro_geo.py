"""Write the real-data example's inputs from matplotlib's bundled Jacksboro DEM.

* ``examples/jacksboro_dem.tif``: the DEM as a GeoTIFF with its true georeference. The
  sample file (``jacksboro_fault_dem.npz``, 3 arc-second cells, elevations in metres) gives the
  cell size ``dx = dy`` in degrees and the edges: west ``xmin = -84.41375``, east ``xmax``;
  its ``ymin`` and ``ymax`` are swapped (``ymin`` holds the north edge, 36.73292, ``ymax`` the
  south edge, 36.44625: ``344 dy`` is their difference), and rows run from north to south, as
  matplotlib's hill-shading example draws them. The CRS is geographic WGS84 (EPSG:4326),
  SRTM's; vertical units metres.
* ``examples/jacksboro_zones.geojson``: restricted areas drawn on it: three polygons (one
  concave) across the direct line from the Powell valley launch to the plateau, and one
  circle (a ``Point`` with ``radius_m``).

Run from the repository root: ``python scripts/make_jacksboro_geo.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.cbook as cbook
import numpy as np
import rasterio
from rasterio.transform import from_origin

from uavjax.geo.frame import frame

ROOT = Path(__file__).resolve().parents[1]
SW = (36.44625, -84.41375, 0.0)  # the DEM's south-west corner

# Zones in km east / north of the south-west corner (converted to lon/lat below).
POLYGONS = {
    "valley airstrip": [(20.4, 7.2), (23.9, 7.6), (24.3, 10.1), (22.0, 11.3), (19.8, 9.6)],
    "quarry (L-shaped)": [(12.5, 13.2), (18.0, 13.4), (18.2, 15.6), (15.6, 15.8), (15.8, 19.2),
                          (12.4, 19.0)],
    "ridge antenna": [(6.3, 21.8), (9.6, 21.0), (10.1, 24.3), (7.2, 25.0)],
}
CIRCLES = {"wildlife refuge": ((20.0, 22.0), 1500.0)}


def write_dem(path: Path) -> None:
    with np.load(cbook.get_sample_data("jacksboro_fault_dem.npz", asfileobj=False)) as d:
        elev = np.asarray(d["elevation"])
        dx, dy = float(d["dx"]), float(d["dy"])
        west, east = float(d["xmin"]), float(d["xmax"])
        north, south = max(float(d["ymin"]), float(d["ymax"])), min(float(d["ymin"]), float(d["ymax"]))
    # The edges span the cells exactly: xmin..xmax and the two y values are cell edges.
    assert abs((east - west) - elev.shape[1] * dx) < 1e-9 and abs((north - south) - elev.shape[0] * dy) < 1e-9
    with rasterio.open(path, "w", driver="GTiff", height=elev.shape[0], width=elev.shape[1],
                       count=1, dtype=elev.dtype.name, crs="EPSG:4326",
                       transform=from_origin(west, north, dx, dy), compress="deflate") as dst:
        dst.write(elev, 1)
        dst.set_band_unit(1, "metre")
        dst.update_tags(source="matplotlib sample data jacksboro_fault_dem.npz")


def write_zones(path: Path) -> None:
    fr = frame(SW, "km")

    def lonlat(x, y):
        lat, lon, _ = fr.to_geodetic([x, y, 0.0])
        return [round(float(lon), 7), round(float(lat), 7)]

    feats = []
    for name, ring in POLYGONS.items():
        coords = [lonlat(*v) for v in ring] + [lonlat(*ring[0])]
        feats.append({"type": "Feature", "properties": {"name": name},
                      "geometry": {"type": "Polygon", "coordinates": [coords]}})
    for name, ((x, y), r) in CIRCLES.items():
        feats.append({"type": "Feature", "properties": {"name": name, "radius_m": r},
                      "geometry": {"type": "Point", "coordinates": lonlat(x, y)}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}, indent=1) + "\n")


if __name__ == "__main__":
    write_dem(ROOT / "examples" / "jacksboro_dem.tif")
    write_zones(ROOT / "examples" / "jacksboro_zones.geojson")
    print("wrote examples/jacksboro_dem.tif and examples/jacksboro_zones.geojson")
