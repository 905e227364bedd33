"""Write random solvable maps as scenario files (``docs/scenario-files.md``).

    python scripts/make_maps.py --out maps/ --count 10 --first-seed 0 --peaks 5-9 --zones 4-8

Each map ``map-<seed>.toml`` is drawn by :func:`uavjax.mapgen.generate` (same seed and
settings, same file) and has a witness, a certified feasible path; ``index.json`` lists the
maps with their witnesses. Plan on one with ``python -m uavjax.run maps/map-0.toml``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def _pair(kind):
    def parse(text: str):
        if text.strip().startswith("-"):  # every pair here is a count or a size: none negative
            raise argparse.ArgumentTypeError(f"must be >= 0 (LOW-HIGH or one value), got {text!r}")
        lo, _, hi = text.partition("-")
        hi = hi or lo
        try:
            return kind(lo), kind(hi)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected LOW-HIGH or one value, got {text!r}") from None

    return parse


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="folder for the .toml files")
    p.add_argument("--count", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--peaks", type=_pair(int), default=(5, 9), help="number of peaks, LOW-HIGH")
    p.add_argument("--peak-height", type=_pair(float), default=(0.8, 2.8))
    p.add_argument("--peak-L", type=_pair(float), default=(100.0, 300.0),
                   help="contour parameters L1, L2 of the peaks")
    p.add_argument("--zones", type=_pair(int), default=(4, 8), help="number of no-fly zones")
    p.add_argument("--zone-radius", type=_pair(float), default=(20.0, 50.0))
    p.add_argument("--no-overlap", action="store_true", help="zones may not overlap")
    p.add_argument("--placement", default="corners", help="corners | random")
    p.add_argument("--size", type=_pair(float), default=(300.0, 300.0), help="box X-Y")
    p.add_argument("--z-max", type=float, default=4.0)
    p.add_argument("--waypoints", type=int, default=20)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    from uavjax import mapgen, problem

    try:
        settings = mapgen.MapSettings(
            size=args.size, z_max=args.z_max, n_peaks=args.peaks, peak_height=args.peak_height,
            peak_L=args.peak_L, n_zones=args.zones, zone_radius=args.zone_radius,
            zone_overlap=not args.no_overlap, placement=args.placement,
            n_waypoints=args.waypoints)
        if args.count < 1:
            raise mapgen.MapError(f"--count: must be >= 1, got {args.count}")
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            raise mapgen.MapError(f"--out: {args.out!r} is a file, not a folder")
        os.makedirs(args.out, exist_ok=True)
        index = []
        for seed in range(args.first_seed, args.first_seed + args.count):
            m = mapgen.generate(seed, settings)
            path = os.path.join(args.out, f"{m.scenario.name}.toml")
            note = (f"random map: uavjax.mapgen.generate({seed}) with {settings}\n"
                    f"witness (certified, {m.attempts} draw(s)): see index.json")
            with open(path, "w") as fh:
                fh.write(mapgen.to_toml(m, comment=note))
            f1, f2 = (float(v) for v in problem.evaluate(m.witness, m.scenario).objectives)
            index.append({"file": os.path.basename(path), "seed": seed, "attempts": m.attempts,
                          "zones": int(m.scenario.zones_r.shape[0]),
                          "peaks": int(m.scenario.terrain.h.shape[0]),
                          "witness_f1": f1, "witness_f2": f2, "witness": m.witness.tolist()})
            print(f"{path}: {index[-1]['zones']} zones, {index[-1]['peaks']} peaks, "
                  f"witness f1 = {f1:.4f}, f2 = {f2:.4f}")
        with open(os.path.join(args.out, "index.json"), "w") as fh:
            json.dump({"settings": repr(settings), "maps": index}, fh, indent=1)
    except (mapgen.MapError, OSError) as e:
        print(f"make_maps: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
