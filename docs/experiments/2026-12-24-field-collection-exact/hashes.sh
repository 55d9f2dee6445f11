#!/bin/bash
# Collect 2 plants (or $3) of the recipes paper, field and tabletop from checkouts $1 (OLD) and $2 (NEW), hash
# every file, and say which files differ.
# OLD NEW checkouts; recipe list; plants
export LP_NUM_THREADS=1
OLD=$1; NEW=$2; P=${3:-2}
for c in OLD NEW; do for r in paper field tabletop; do
  (cd ${!c} && python -m berrydata collect --recipe $r --plants $P --renderer gl --workers 1 --overwrite --out /tmp/hash-$c-$r > /dev/null)
  (cd /tmp/hash-$c-$r && find . -type f | sort | xargs sha1sum) > /tmp/hash-$c-$r.txt
done; done
for r in paper field tabletop; do
  if cmp -s /tmp/hash-OLD-$r.txt /tmp/hash-NEW-$r.txt; then echo "$r: every file the same ($(wc -l < /tmp/hash-NEW-$r.txt) files)";
  else echo "$r: $(diff /tmp/hash-OLD-$r.txt /tmp/hash-NEW-$r.txt | grep -c '^>') of $(wc -l < /tmp/hash-NEW-$r.txt) files differ: $(diff /tmp/hash-OLD-$r.txt /tmp/hash-NEW-$r.txt | grep '^>' | awk '{print $3}' | sed 's#/[^/]*$##' | sort | uniq -c | tr '\n' ' ')"; fi
done
