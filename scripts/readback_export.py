"""Read a run folder's exported files back with the ecosystem's own readers.

    python scripts/readback_export.py RUN_FOLDER SCENARIO [--stem NAME]

``RUN_FOLDER`` holds ``NAME.waypoints``, ``NAME.plan`` and ``NAME.geojson`` (as
``python -m uavjax.run SCENARIO --export geojson,plan,waypoints`` writes them; ``NAME``
defaults to the one ``.waypoints`` file there). Prints: the waypoints as pymavlink's
``mavwp.MAVWPLoader`` reads them, turned back into the scenario's local frame and certified
by ``uavjax.certify`` (so what an autopilot would load is checked, not the run's own arrays);
the ``.plan`` validated against QGroundControl's plan schema (``tests/data``), with its counts;
the GeoJSON's zone polygons checked valid by shapely and the path tested against them.
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import jsonschema
import numpy as np
from pymavlink import mavwp
from shapely.geometry import shape

from uavjax import export, problem, scenarios

SCHEMA = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "tests", "data",
                      "qgc_plan.schema.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder")
    ap.add_argument("scenario")
    ap.add_argument("--stem")
    args = ap.parse_args()
    stem = args.stem or os.path.splitext(os.path.basename(
        glob.glob(os.path.join(args.folder, "*.waypoints"))[0]))[0]
    base = os.path.join(args.folder, stem)
    sc = scenarios.load(args.scenario)

    loader = mavwp.MAVWPLoader()
    n = loader.load(base + ".waypoints")
    pts = np.array([export.geodetic_to_local(loader.wp(j).x, loader.wp(j).y, loader.wp(j).z, sc.origin, sc.units)
                    for j in range(n)])
    cert = problem.certify(pts[None], sc)
    print(f"pymavlink read {n} waypoints; certified from the file: {bool(cert.certified[0])}"
          + ("" if cert.certified[0] else f" ({'; '.join(cert.reasons(0))})"))

    with open(base + ".plan") as fh:
        plan = json.load(fh)
    with open(SCHEMA) as fh:
        jsonschema.validate(plan, json.load(fh))
    fence = plan.get("geoFence", {})
    print(f".plan valid against {os.path.basename(SCHEMA)}: {len(plan['mission']['items'])} mission "
          f"items, {len(fence.get('circles', []))} circle and {len(fence.get('polygons', []))} polygon fences")

    with open(base + ".geojson") as fh:
        feats = json.load(fh)["features"]
    lines = [shape(f["geometry"]) for f in feats if f["geometry"]["type"] in ("LineString", "MultiLineString")]
    zones = [shape(f["geometry"]) for f in feats if f["geometry"]["type"] in ("Polygon", "MultiPolygon")]
    hit = any(line.intersects(z) for line in lines for z in zones)
    print(f".geojson: {len(zones)} zone polygons, all valid: {all(z.is_valid for z in zones)}; "
          f"the path intersects {'a zone' if hit else 'none of them'}")


if __name__ == "__main__":
    main()
