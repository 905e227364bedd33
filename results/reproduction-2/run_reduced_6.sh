#!/bin/bash
# Sixth invocation of the reduced run: scenario 2, NSGA-II-PM and MS-PM with one departure at
# a time (programs in the cache from scenario 3).
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
O=results/reproduction-2
KEYS=intended__scenario2__nsga2-pm+point__paper,intended__scenario2__ms-pm+point__paper,intended__scenario2__nsga2-pm+rate__paper,intended__scenario2__ms-pm+rate__paper
echo "=== start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -f "wall %e s, user %U s, sys %S s" nice -n 10 python scripts/reproduce.py \
  --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume \
  --keep-order --keys "$KEYS"
echo "=== end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
