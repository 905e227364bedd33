#!/bin/bash
# Fourth invocation of the reduced run: ANSGA-III-PM on scenario 3, ours and as printed (the
# paper has it feasible there), started when the third ended.
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
O=results/reproduction-2
KEYS=intended__scenario3__ansga3-pm__paper,intended__scenario3__ansga3-pm+printed__paper
echo "=== start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -f "wall %e s, user %U s, sys %S s" nice -n 10 python scripts/reproduce.py \
  --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume \
  --keep-order --keys "$KEYS"
echo "=== end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
