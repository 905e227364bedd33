#!/bin/bash
# Third invocation of the reduced run: the ablation readings under the literal g3 (under the
# intended g3 none of the four ended feasible on scenario 3), started when the second ended.
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
O=results/reproduction-2
KEYS=literal-g3__scenario3__ansga3-pps-de-vec__paper,literal-g3__scenario3__ansga3-pps-knee-vec__paper,literal-g3__scenario3__ansga3-pps-de-pm__paper,literal-g3__scenario3__ansga3-pps-knee-pm__paper
echo "=== start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -f "wall %e s, user %U s, sys %S s" nice -n 10 python scripts/reproduce.py \
  --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume \
  --keep-order --keys "$KEYS"
echo "=== end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
