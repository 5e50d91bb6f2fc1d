#!/usr/bin/env bash
# Runs every shipped scenario in lock-step with two builds of `cohort` and compares what each
# run wrote byte for byte: record.csv, record.mcap and criteria.json (a refactor must not change
# one bit of any lock-step run). Prints one line per scenario with the digests.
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
  line="$id: exit $(cat "$work/$id.old.rc")/$(cat "$work/$id.new.rc")"
  for out in record.csv record.mcap criteria.json; do
    a=$(sha256sum <"$work/old/$id/$out" 2>/dev/null | cut -c1-16)
    b=$(sha256sum <"$work/new/$id/$out" 2>/dev/null | cut -c1-16)
    if [ -n "$a" ] && [ "$a" = "$b" ]; then line="$line, $out $a"; else line="$line, $out DIFFERENT ($a / $b)"; status=1; fi
  done
  echo "$line"
  rm -rf "$work/old/$id" "$work/new/$id"
done
exit $status
