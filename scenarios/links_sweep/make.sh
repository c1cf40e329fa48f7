#!/bin/sh
# Regenerate the link-count sweep's grids (2-5 links on IEEE 39 and IEEE 68) from the
# neutral case files: `sh scenarios/links_sweep/make.sh SHARED/grids` from the repository root.
# Link placements and the two explicit solver sizes are documented in README.md.
set -e
SRC=${1:?usage: make.sh SHARED_GRIDS_DIR}
HERE=scenarios/links_sweep
CONV=scenarios/ieee39_2links/convert.py
L39="HVDC1:8-16:200 HVDC2:2-26:150 HVDC3:14-4:100 HVDC4:17-27:100 HVDC5:18-3:100"
L68="HVDC1:36-16:200 HVDC2:41-1:150 HVDC3:52-45:150 HVDC4:50-51:100 HVDC5:30-9:100"
one() { # case links region_samples
  case=$1; n=$2; rs=$3
  if [ "$case" = ieee39 ]; then all=$L39; else all=$L68; fi
  args=""; k=0
  for l in $all; do k=$((k + 1)); [ $k -le "$n" ] && args="$args --link $l"; done
  mkdir -p "$HERE/${case}_${n}links"
  python3 "$CONV" "$SRC/$case.json" "$HERE/${case}_${n}links/grid.json" \
    --name "$case with $n VSC-HVDC links (links_sweep)" --region-samples "$rs" $args
  # The certificate size the design-time default will bring (2,000 host solves), and
  # the voltage-margin band of every link (README.md).
  python3 - "$HERE/${case}_${n}links/grid.json" <<'PY'
import json, sys
p = sys.argv[1]
g = json.load(open(p, encoding="utf-8"))
g["controller"]["solver"]["certificate_samples"] = 2000
# Voltage-margin control at the power-controlling end: 10 % of U_DC (inside the +-20 % trips).
for h in g["hvdc"]:
    h["dc_voltage_margin_pu"] = round(0.1 * h["u_dc_pu"], 12)
open(p, "w", encoding="utf-8").write(json.dumps(g, indent=2) + "\n")
PY
}
one ieee39 2 300; one ieee39 3 300; one ieee39 4 150; one ieee39 5 80
one ieee68 2 300; one ieee68 3 200; one ieee68 4 100; one ieee68 5 60
