#!/usr/bin/env bash
# Runs every shipped scenario in lock-step with two builds of `cohort` and compares the
# records byte for byte (a refactor must not change one bit of any lock-step run).
# Usage: tools/compare-records.sh OLD_COHORT NEW_COHORT [SCENARIO…]
set -uo pipefail
old=$1 new=$2; shift 2
cd "$(dirname "$0")/.."
files=("$@")
[ ${#files[@]} -eq 0 ] && files=(scenarios/s*.toml)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
status=0
for f in "${files[@]}"; do
  id=$(basename "$f" .toml)
  for side in old new; do
    bin=$old; [ $side = new ] && bin=$new
    "$bin" launch "$f" --mode lockstep --record "$work/$side/$id" >"$work/$id.$side.log" 2>&1
    echo $? >"$work/$id.$side.rc"
  done
  a=$(sha256sum <"$work/old/$id/record.csv" 2>/dev/null | cut -c1-16)
  b=$(sha256sum <"$work/new/$id/record.csv" 2>/dev/null | cut -c1-16)
  rows=$(($(wc -l <"$work/new/$id/record.csv" 2>/dev/null || echo 1) - 1))
  verdict=identical
  if [ -z "$a" ] || [ "$a" != "$b" ]; then verdict=DIFFERENT; status=1; fi
  echo "$id: rows $rows, exit $(cat "$work/$id.old.rc")/$(cat "$work/$id.new.rc"), sha256 $a / $b: $verdict"
done
exit $status
