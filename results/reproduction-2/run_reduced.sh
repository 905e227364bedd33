#!/bin/bash
# The reduced matrix of the reproduction's second pass (10 runs x 500 generations, seed 0),
# in priority order (--keep-order), two workers, niced; cut at a fixed wall-clock time by the
# caller. A first invocation with the default order (longest first) ran the four
# configurations intended__scenario{2,3}__ms-pm{,+printed,+point,+rate} listed in run.log.
cd "$(dirname "$0")/../.."
export PYTHONPATH=$PWD
O=results/reproduction-2
k() { local r=$1 s=$2 m=$3; shift 3; local out=""; for a in "$@"; do out="$out,${r}__${s}__${a}__${m}"; done; echo "${out#,}"; }
KEYS="$(k intended scenario3 paper ms-pm ms-pm+printed)"
KEYS="$KEYS,$(k intended scenario2 paper nsga2-pm nsga2-pm+printed)"
KEYS="$KEYS,$(k intended scenario3 paper nsga2-pm nsga2-pm+printed)"
KEYS="$KEYS,$(k intended scenario3 paper ansga3-pps-de-pm ansga3-pps-knee-pm ansga3-pps-de-vec ansga3-pps-knee-vec)"
KEYS="$KEYS,$(k literal-g3 scenario3 paper nsga2-pm+point ms-pm+point)"
KEYS="$KEYS,$(k intended scenario3 safe nsga2-pm ms-pm pps)"
KEYS="$KEYS,$(k literal-g3 scenario3 paper ansga3-pps+point)"
KEYS="$KEYS,$(k intended scenario3 paper ansga3-pps ansga3-pps+printed nsga2-pm+point nsga2-pm+rate ansga3-pps-de+rate1 ansga3-pps-de)"
echo "=== start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -f "wall %e s, user %U s, sys %S s" nice -n 10 python scripts/reproduce.py \
  --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume \
  --keep-order --keys "$KEYS"
echo "=== end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
