#!/usr/bin/env bash
# The M4F cost model of the generated f32 controller's step (issue 10, item 3b):
#
#   1. writes firmware/data/hard_states.rs: 160 measured states x_ss + x̃, x̃ uniform in the
#      certificate's region (angles ±1.5·δ_max, speeds ±1.5·region_speed_rad_s) scaled by a
#      factor uniform in [0.05, 1] (deterministic, seed 10), so that cold solves need from
#      0 to ~150 working-set changes;
#   2. builds the firmware with `--features cost-model` (one cold `step` per state) and boots
#      it on QEMU mps2-an386 with the insncount plugin bracketing each step;
#   3. fits instructions = a + b·iterations + c·iterations·|W| (|W| the final working-set
#      size) by least squares and writes generator/data/m4f_cost.json, which the generator
#      reads for the certified worst case.
#
# Run from anywhere: bash firmware/cost-model.sh. Needs what .ci/firmware-check.sh needs
# (the thumbv7em-none-eabihf target, qemu-system-arm, a C compiler) and python3 + numpy.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
SHARED=${FW_SHARED:-$ROOT/../shared/firmware}
TARGET=thumbv7em-none-eabihf
OUT=firmware/target/cost-model
mkdir -p "$OUT"
NM=$(command -v llvm-nm || command -v rust-nm || command -v nm)
CC=${CC:-gcc}

python3 - <<'PY'
import random, re
text = open("generated/src/controller_f32.rs").read()
x_ss = [float(v) for v in re.search(r"pub static X_SS: \[Real; NX\] = \[([^\]]*)\]", text).group(1).split(",")]
delta, speed = 1.0, 1.0  # grid.json: angle_max_rad, region_speed_rad_s (defaults)
rng = random.Random(10)
rows = []
for k in range(160):
    s = rng.uniform(0.05, 1.0) * 1.5
    dev = [rng.uniform(-1, 1) * s * (delta if i < 4 else speed) for i in range(8)]
    rows.append([x_ss[i] + dev[i] for i in range(8)])
with open("firmware/data/hard_states.rs", "w") as f:
    f.write("// Written by `bash firmware/cost-model.sh`. Do not edit.\n")
    f.write("// Measured states x_ss + x̃ for the cost model: x̃ uniform in the certificate's region scaled by U[0.05, 1] (seed 10).\n")
    f.write("/// The hard states (θ1..θ4 rad, θ̇1..θ̇4 rad/s).\n")
    f.write(f"pub static STATES: [[f32; 8]; {len(rows)}] = [\n")
    for r in rows:
        f.write("    [" + ", ".join(f"{v:.6}" for v in r) + "],\n")
    f.write("];\n")
PY

PLUGIN=$OUT/insncount.so
qemu_major=$(qemu-system-arm --version | head -n 1 | sed -nE 's/.*version ([0-9]+)\..*/\1/p')
api=2
[ "${qemu_major:-9}" -lt 9 ] && api=1
"$CC" -O2 -shared -fPIC -fvisibility=hidden -DINSNCOUNT_API=$api -o "$PLUGIN" "$SHARED/insncount/insncount.c"
(cd firmware && cargo build --release --target "$TARGET" --features cost-model) >"$OUT/build.log" 2>&1
ELF=$OUT/cost-model.elf
cp "firmware/target/$TARGET/release/firmware" "$ELF"
start=$("$NM" "$ELF" | awk '$3 == "fw_step_begin" {print $1}')
stop=$("$NM" "$ELF" | awk '$3 == "fw_step_end" {print $1}')
rm -f "$OUT/counts"
timeout 600 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none \
    -serial none -semihosting-config enable=on,target=native \
    -plugin "$PLUGIN,start=0x$start,stop=0x$stop,out=$OUT/counts" -kernel "$ELF" >"$OUT/out" 2>"$OUT/err"

TOOLCHAIN=$(rustc --version) QEMU=$(qemu-system-arm --version | head -n 1) python3 - <<'PY'
import json, os, re
import numpy as np
out = "firmware/target/cost-model"
counts = {}
for line in open(f"{out}/counts"):
    m = re.match(r"insncount: region (\d+) = (\d+)", line)
    if m:
        counts[int(m.group(1))] = int(m.group(2))
base = counts[0]
rows = []
for line in open(f"{out}/out"):
    m = re.match(r"fw: cost (\d+) iterations=(\d+) working_set=(\d+) seeded=(\d+) status=(\d+)", line)
    if m:
        k, it, w, sd, st = map(int, m.groups())
        rows.append((counts[k + 1] - base, it, w, st, sd))
y = np.array([r[0] for r in rows], float)
it = np.array([r[1] for r in rows], float)
w = np.array([r[2] for r in rows], float)
sd = np.array([r[4] for r in rows], float)
# The seed of s entries (qp::Workspace::seed_working_set) factorises them from scratch:
# Σₖ k Gram entries and a forward substitution of k²/2 per entry, ≈ s²/2 and s³/6.
A = np.column_stack([np.ones_like(it), it, it * w, sd * sd, sd * sd * sd])
coef, *_ = np.linalg.lstsq(A, y, rcond=None)
pred = A @ coef
rel = np.abs(pred - y) / y
ctrl = open("generated/src/controller_f32.rs").read()
dim = lambda name: int(re.search(rf"pub const {name}: usize = (\d+);", ctrl).group(1))
model = {
    "format": "m4f-cost/1",
    "nz": dim("NZ"),
    "nc": dim("NC"),
    "what": "instructions of one f32 mpc::step on the emulated Cortex-M4F (QEMU mps2-an386, insncount plugin, markers excluded), cold, as a + b·iterations + c·iterations·|W| + d·s² + e·s³ (|W| the final working-set size, s the entries seeded from the base guess)",
    "a": round(float(coef[0]), 1),
    "b": round(float(coef[1]), 3),
    "c": round(float(coef[2]), 3),
    "d": round(float(coef[3]), 4),
    "e": round(float(coef[4]), 5),
    "seeded_max": int(sd.max()),
    "steps": len(rows),
    "iterations_max": int(it.max()),
    "working_set_max": int(w.max()),
    "instructions_max": int(y.max()),
    "max_relative_residual": round(float(rel.max()), 4),
    "median_relative_residual": round(float(np.median(rel)), 4),
    "command": "bash firmware/cost-model.sh",
    "toolchain": os.environ["TOOLCHAIN"],
    "qemu": os.environ["QEMU"],
}
with open("generator/data/m4f_cost.json", "w") as f:
    json.dump(model, f, indent=2, ensure_ascii=False)
    f.write("\n")
print(json.dumps(model, indent=2, ensure_ascii=False))
for r in sorted(rows, key=lambda r: r[1])[:: max(1, len(rows) // 12)]:
    print("steps: instructions %9d  iterations %3d  |W| %2d  status %d  seeded %2d" % r)
PY
