#!/bin/bash
# Fifth invocation of the reduced run: scenario 2 (Table 7), ANSGA-III-PPS ours and as printed and
# the four ablation readings, started when the fourth ended (all programs in the cache).
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
O=results/reproduction-2
KEYS=intended__scenario2__ansga3-pps__paper,intended__scenario2__ansga3-pps+printed__paper,intended__scenario2__ansga3-pps-de-vec__paper,intended__scenario2__ansga3-pps-knee-vec__paper,intended__scenario2__ansga3-pps-de-pm__paper,intended__scenario2__ansga3-pps-knee-pm__paper
echo "=== start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -f "wall %e s, user %U s, sys %S s" nice -n 10 python scripts/reproduce.py \
  --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume \
  --keep-order --keys "$KEYS"
echo "=== end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
