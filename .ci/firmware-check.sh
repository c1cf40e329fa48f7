#!/usr/bin/env bash
# Firmware check: the generated controller on an emulated Cortex-M4F (QEMU mps2-an386),
# bit-identical to the host, with instruction counts and footprint.
#
#   1. installs the Rust target thumbv7em-none-eabihf and qemu-system-arm where missing,
#      through the shared tools' install.sh (never apt-get directly); if either cannot be
#      had: ONE line "SKIP: ..." and exit 0;
#   2. builds the insncount QEMU plugin and the firmware (firmware/, f32 and f64);
#   3. boots each under `timeout` with the plugin bracketing every `step` between the
#      markers fw_step_begin/fw_step_end, and diffs the printed outputs with the host's
#      firmware/data/expected_{f32,f64}.txt bit for bit (exit status, timeout, HardFault,
#      panic or any difference fails);
#   4. reports instructions per step (median, worst; the markers' own cost, region 0, is
#      subtracted), flash (text + rodata + data image), static RAM (data + bss) and the
#      stack high-water mark (cortex-m-rt paints the stack at reset, the firmware scans it);
#   5. gates the worst f32 step against F32_WORST_STEP_MAX;
#   6. negative controls: a planted panic, a planted HardFault and a planted one-bit
#      difference (firmware features negative-control-*) must each make the check fail.
#
# One line PASS/FAIL per check (INFO lines are not checks); exit 1 if any failed.
# Logs and outputs: firmware/target/check/. Regenerate the recording with
#   cargo run -p runtime --release -- record --out firmware/data
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
started=$SECONDS
TARGET=thumbv7em-none-eabihf
# The shared firmware tools: ../shared/firmware in CI (next to the clone); override with FW_SHARED.
SHARED=${FW_SHARED:-$ROOT/../shared/firmware}
FW_TARGET_DIR=firmware/target
ELF_DIR=$FW_TARGET_DIR/$TARGET/release
OUT=$FW_TARGET_DIR/check
DATA=firmware/data
QEMU_TIMEOUT_S=${FW_QEMU_TIMEOUT_S:-120}
mkdir -p "$OUT"

# Regression gate on the worst f32 step, in guest instructions (markers excluded).
# Measured 138,916 on the recorded sequence (rustc 1.95.0, opt-level 3, fat LTO, default
# target-cpu, QEMU 10.0.2); gate = round(1.25 × 138,916). Instruction counts depend on
# the compiler version and flags: re-measure and update this when the toolchain moves.
F32_WORST_STEP_MAX=173645
# The design goal (issue): worst f32 step under this many instructions. Reported, not gated.
F32_BUDGET=150000

passed=0
failed=0
pass() { echo "PASS: $*"; passed=$((passed + 1)); }
fail() { echo "FAIL: $*"; failed=$((failed + 1)); }
show() { sed -e 's/^/    | /' "$1" | tail -n 25; }
skip() {
    echo "SKIP: $*"
    exit 0
}

# ---------------------------------------------------------------------------------------
# 1. Target and QEMU.
has_target() { [ -d "$(rustc --print sysroot)/lib/rustlib/$TARGET/lib" ]; }
have_qemu() {
    command -v qemu-system-arm >/dev/null &&
        qemu-system-arm -machine help 2>/dev/null | grep -q "^mps2-an386 "
}
if ! has_target || ! have_qemu; then
    [ -x "$SHARED/install.sh" ] || [ -f "$SHARED/install.sh" ] ||
        skip "the $TARGET target or qemu-system-arm (mps2-an386) is missing and there is no $SHARED/install.sh to install them"
    set +e
    install_out=$(bash "$SHARED/install.sh" 2>&1)
    rc=$?
    set -e
    echo "$install_out" >"$OUT/install.log"
    if [ $rc != 0 ]; then
        reason=$(grep -m1 -o 'SKIP: .*' <<<"$install_out" | sed 's/^SKIP: //' || true)
        skip "${reason:-install.sh exited with $rc}; the firmware checks did not run"
    fi
fi
has_target || skip "target $TARGET still missing; the firmware checks did not run"
have_qemu || skip "qemu-system-arm with mps2-an386 still missing; the firmware checks did not run"
CC=${CC:-cc}
command -v "$CC" >/dev/null || CC=gcc
command -v "$CC" >/dev/null || skip "no C compiler to build the insncount plugin; the firmware checks did not run"
SIZE=$(command -v llvm-size || command -v rust-size || command -v size || true)
NM=$(command -v llvm-nm || command -v rust-nm || command -v nm || true)
[ -n "$NM" ] || skip "no nm/llvm-nm to find the marker addresses; the firmware checks did not run"
qemu_version=$(qemu-system-arm --version | head -n 1)
echo "INFO: $(rustc --version); $qemu_version"

# ---------------------------------------------------------------------------------------
# 2. The plugin and the builds.
qemu_major=$(sed -nE 's/.*version ([0-9]+)\..*/\1/p' <<<"$qemu_version")
api=2
[ "${qemu_major:-9}" -lt 9 ] && api=1
PLUGIN=$OUT/insncount.so
if "$CC" -O2 -shared -fPIC -fvisibility=hidden -DINSNCOUNT_API=$api -o "$PLUGIN" \
    "$SHARED/insncount/insncount.c" >"$OUT/plugin.log" 2>&1; then
    pass "insncount plugin builds (API $api)"
else
    fail "insncount plugin does not build (log $OUT/plugin.log)"
    show "$OUT/plugin.log"
    echo "firmware-check: $passed passed, $failed failed"
    exit 1
fi

# build NAME FEATURES: builds the firmware with FEATURES into $OUT/NAME.elf.
build() {
    local name=$1 features=$2
    # From firmware/, so that its .cargo/config.toml (target, -Tlink.x) applies.
    local args=(build --release --target "$TARGET")
    [ -n "$features" ] && args+=(--features "$features")
    if (cd firmware && cargo "${args[@]}") >"$OUT/build-$name.log" 2>&1; then
        cp "$ELF_DIR/firmware" "$OUT/$name.elf"
        return 0
    fi
    return 1
}

# boot NAME: boots $OUT/NAME.elf with the plugin; stdout in NAME.out, counts in NAME.counts.
# Returns QEMU's exit status (124: timeout).
boot() {
    local name=$1 elf=$OUT/$1.elf start stop
    start=$("$NM" "$elf" | awk '$3 == "fw_step_begin" {print $1}')
    stop=$("$NM" "$elf" | awk '$3 == "fw_step_end" {print $1}')
    if [ -z "$start" ] || [ -z "$stop" ]; then
        echo "no marker symbols in $elf" >"$OUT/$name.err"
        return 99
    fi
    rm -f "$OUT/$name.counts"
    timeout "$QEMU_TIMEOUT_S" qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic \
        -monitor none -serial none -semihosting-config enable=on,target=native \
        -plugin "$PLUGIN,start=0x$start,stop=0x$stop,out=$OUT/$name.counts" \
        -kernel "$elf" >"$OUT/$name.out" 2>"$OUT/$name.err"
}

# compare NAME EXPECTED: the sample lines of NAME.out against EXPECTED; diff in NAME.diff.
compare() {
    grep -E '^[0-9]' "$OUT/$1.out" | diff "$2" - >"$OUT/$1.diff"
}

# stats NAME: "median worst worst_index min" of the per-step counts minus region 0.
stats() {
    awk '/^insncount: region/ {n[$3] = $5}
         END {
             base = n[0]; m = 0
             for (k = 1; (k in n); k++) { c = n[k] - base; v[++m] = c; if (c > w) { w = c; wi = k - 1 } }
             if (m == 0) { print "0 0 -1 0"; exit }
             # insertion sort (m is a few hundred)
             for (i = 2; i <= m; i++) { x = v[i]; j = i - 1; while (j > 0 && v[j] > x) { v[j + 1] = v[j]; j-- }; v[j + 1] = x }
             med = (m % 2) ? v[(m + 1) / 2] : int((v[m / 2] + v[m / 2 + 1]) / 2)
             print med, v[m], wi, v[1], m, base
         }' "$OUT/$1.counts"
}

# footprint NAME: "flash ram" in bytes (flash: vector table, text, rodata and the data
# image; RAM: data + bss + uninit, the stack excluded).
footprint() {
    "$SIZE" -A "$OUT/$1.elf" | awk '
        $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
        $1 == ".data" { flash += $2; ram += $2 }
        $1 == ".bss" || $1 == ".uninit" { ram += $2 }
        END { print flash + 0, ram + 0 }'
}

samples=$(grep -c . "$DATA/expected_f32.txt")
declare -A WORST
for p in f32 f64; do
    features=
    [ $p = f64 ] && features=f64
    if ! build "$p" "$features"; then
        fail "$p: the firmware does not build for $TARGET (log $OUT/build-$p.log)"
        show "$OUT/build-$p.log"
        continue
    fi
    pass "$p: firmware builds for $TARGET"
    set +e
    boot "$p"
    rc=$?
    set -e
    if [ $rc = 124 ]; then
        fail "$p: QEMU timed out after ${QEMU_TIMEOUT_S} s"
        continue
    elif [ $rc != 0 ]; then
        fail "$p: the guest exited with status $rc: $(grep -m1 '^fw: \(PANIC\|HARDFAULT\)' "$OUT/$p.out" || head -c 300 "$OUT/$p.err")"
        continue
    fi
    if grep -q '^fw: constants_intact=1 ' "$OUT/$p.out"; then
        pass "$p: boot integrity check: $(sed -nE 's/^fw: constants_intact=1 crc=([0-9a-f]+).*/CRC-32 of the constant tables 0x\1 = the emitted CONSTANTS_CRC32/p' "$OUT/$p.out")"
    else
        fail "$p: boot integrity check missing or failed: $(grep -m1 '^fw: constants_intact' "$OUT/$p.out" || echo 'no line')"
    fi
    if compare "$p" "$DATA/expected_$p.txt"; then
        pass "$p: $samples/$samples outputs bit-identical to the host (command bits, status, sample, qp status, iterations)"
    else
        fail "$p: outputs differ from $DATA/expected_$p.txt ($(grep -c '^[<>]' "$OUT/$p.diff") diff lines, $OUT/$p.diff)"
        head -n 6 "$OUT/$p.diff" | sed -e 's/^/    | /'
    fi
    read -r med worst wi mn regions base < <(stats "$p")
    if [ "$regions" != "$samples" ]; then
        fail "$p: insncount saw $regions step regions, expected $samples"
    fi
    WORST[$p]=$worst
    iters=$(sed -n "$((wi + 1))p" "$DATA/expected_$p.txt" | awk '{print $NF}')
    read -r flash ram < <(footprint "$p")
    stack=$(sed -nE 's/^fw: stack_high_water_bytes=([0-9]+).*/\1/p' "$OUT/$p.out")
    ctrl_bytes=$(sed -nE 's/.*controller_bytes=([0-9]+).*/\1/p' "$OUT/$p.out")
    echo "INFO: $p: instructions per step: median $med, worst $worst (sample $wi, $iters QP iterations), min $mn (markers' $base excluded)"
    echo "INFO: $p: flash $flash B (text+rodata), static RAM $ram B (data+bss; the Controller is $ctrl_bytes B), stack high-water $stack B"
done

# ---------------------------------------------------------------------------------------
# The boot integrity check's cost (INFO): region 1 of the integrity-cost build is one
# constants_intact() (the CRC-32 over every constant table in flash).
for p in f32 f64; do
    features=integrity-cost
    [ $p = f64 ] && features=integrity-cost,f64
    if build "crc-$p" "$features"; then
        set +e
        boot "crc-$p"
        rc=$?
        set -e
        if [ $rc = 0 ] && grep -q '^fw: integrity_cost_run intact=1' "$OUT/crc-$p.out"; then
            n=$(awk '/^insncount: region/ {n[$3] = $5} END {print n[1] - n[0]}' "$OUT/crc-$p.counts")
            echo "INFO: $p: boot integrity check constants_intact(): $n instructions ($(awk -v n="$n" 'BEGIN {printf "%.1f", n / 168e3}') ms at 168 MHz, one instruction per cycle)"
        else
            fail "crc-$p: the integrity-cost run failed (exit $rc)"
        fi
    else
        fail "crc-$p: the integrity-cost firmware does not build (log $OUT/build-crc-$p.log)"
    fi
done

# ---------------------------------------------------------------------------------------
# What dominates (INFO): the profile-qp build brackets a shadow mpc::solve_qp (fast path, else qp::solve) on the same p
# and warm start as inside each f32 step; per QP-iteration count, mean instructions of
# the whole step, of qp::solve, and the mean warm working-set size.
if [ -n "${WORST[f32]:-}" ] && build prof profile-qp; then
    set +e
    boot prof
    rc=$?
    set -e
    if [ $rc = 0 ] && compare prof "$DATA/expected_f32.txt" && ! grep -q 'same=false' "$OUT/prof.out"; then
        paste -d' ' \
            <(awk '/^insncount: region/ {n[$3] = $5} END {for (k = 1; (k in n); k++) print n[k] - n[0]}' "$OUT/f32.counts") \
            <(awk '/^insncount: region/ {n[$3] = $5} END {for (k = 1; (k in n); k++) print n[k] - n[0]}' "$OUT/prof.counts") \
            <(sed -nE 's/^fw: qp [0-9]+ iterations=([0-9]+) warm_set=([0-9]+).*/\1 \2/p' "$OUT/prof.out") |
            awk '{ n[$3]++; st[$3] += $1; q[$3] += $2; ws[$3] += $4 }
                 END { for (i = 0; (i in n); i++)
                     printf "INFO: f32 profile: %d QP iterations: %3d steps, mean step %6d, of which the QP %6d (%2d %%), rest (estimate, clipping) %5d; mean warm set %.1f\n",
                         i, n[i], st[i] / n[i], q[i] / n[i], 100 * q[i] / st[i], (st[i] - q[i]) / n[i], ws[i] / n[i] }'
    else
        echo "INFO: f32 profile: the profile-qp run did not reproduce the step (exit $rc); no breakdown"
    fi
fi

# ---------------------------------------------------------------------------------------
# 4b. The PMU state estimator (feature `estimator`): the recorded PMU frames
# (data/pmu_sequence.rs) replayed through `estimate`, bit for bit against the host
# (data/expected_pmu_{f32,f64}.txt); instructions per estimator call (one call per
# sample period, with the frames that arrived in it: 0-7 on this sequence).
pmu_calls=$(grep -c . "$DATA/expected_pmu_f32.txt")
for p in f32 f64; do
    name=est-$p
    features=estimator
    [ $p = f64 ] && features=estimator,f64
    if ! build "$name" "$features"; then
        fail "$name: the estimator firmware does not build (log $OUT/build-$name.log)"
        show "$OUT/build-$name.log"
        continue
    fi
    set +e
    boot "$name"
    rc=$?
    set -e
    if [ $rc != 0 ]; then
        fail "$name: the guest exited with status $rc: $(grep -m1 '^fw: \(PANIC\|HARDFAULT\)' "$OUT/$name.out" || head -c 300 "$OUT/$name.err")"
        continue
    fi
    if compare "$name" "$DATA/expected_pmu_$p.txt"; then
        pass "$name: $pmu_calls/$pmu_calls estimator outputs bit-identical to the host (estimate bits, age, arrived, status, frame counts)"
    else
        fail "$name: outputs differ from $DATA/expected_pmu_$p.txt ($(grep -c '^[<>]' "$OUT/$name.diff") diff lines, $OUT/$name.diff)"
        head -n 6 "$OUT/$name.diff" | sed -e 's/^/    | /'
    fi
    read -r med worst wi mn regions base < <(stats "$name")
    [ "$regions" = "$pmu_calls" ] || fail "$name: insncount saw $regions estimator regions, expected $pmu_calls"
    frames=$(sed -n "$((wi + 1))p" "$DATA/expected_pmu_$p.txt" | awk '{print $(NF - 1) + $NF}')
    est_bytes=$(sed -nE 's/.*estimator_bytes=([0-9]+).*/\1/p' "$OUT/$name.out")
    stack=$(sed -nE 's/^fw: stack_high_water_bytes=([0-9]+).*/\1/p' "$OUT/$name.out")
    echo "INFO: $name: instructions per estimator call: median $med, worst $worst (call $wi, $frames frames), min $mn; Estimator $est_bytes B, stack high-water $stack B"
done

# ---------------------------------------------------------------------------------------
# 5. Gate and budget.
if [ -n "${WORST[f32]:-}" ]; then
    if [ "${WORST[f32]}" -le "$F32_WORST_STEP_MAX" ]; then
        pass "gate: worst f32 step ${WORST[f32]} <= $F32_WORST_STEP_MAX instructions"
    else
        fail "gate: worst f32 step ${WORST[f32]} > $F32_WORST_STEP_MAX instructions (regression)"
    fi
    if [ "${WORST[f32]}" -le "$F32_BUDGET" ]; then
        echo "INFO: budget: worst f32 step ${WORST[f32]} is within the $F32_BUDGET-instruction goal on this sequence"
    else
        echo "INFO: budget: worst f32 step ${WORST[f32]} EXCEEDS the $F32_BUDGET-instruction goal"
    fi
    if [ -n "${WORST[f64]:-}" ]; then
        echo "INFO: f64/f32 worst-step ratio: $(awk -v a="${WORST[f64]}" -v b="${WORST[f32]}" 'BEGIN {printf "%.1f", a / b}')x (soft-float f64)"
    fi
fi

# ---------------------------------------------------------------------------------------
# 5b. The explicit-law fixture (tests/fixtures/explicit_n1): bit-identical to the host's
#     replay (firmware/data/expected_explicit_f32.txt, with the `law` lines), and its
#     instruction counts beside the same QP solved online (feature explicit-online).
for v in explicit explicit-online; do
    if ! build "$v" "$v"; then
        fail "$v: the build failed (log $OUT/build-$v.log)"
        continue
    fi
    set +e
    boot "$v"
    rc=$?
    set -e
    if [ "$rc" != 0 ]; then
        fail "$v: the guest failed (exit status $rc)"
        continue
    fi
    read -r med worst _ _ < <(stats "$v")
    if [ "$v" = explicit ]; then
        if grep -E '^([0-9]|law)' "$OUT/$v.out" | diff "$DATA/expected_explicit_f32.txt" - >"$OUT/$v.diff"; then
            pass "explicit law: bit-identical to the host ($(grep -c '^law 1' "$OUT/$v.out") table lookups); instructions per step median $med, worst $worst"
        else
            fail "explicit law: differs from the host (diff $OUT/$v.diff)"
        fi
    else
        echo "INFO: the explicit fixture's QP solved online: instructions per step median $med, worst $worst"
    fi
done

# ---------------------------------------------------------------------------------------
# 6. Negative controls: each planted fault must be caught by the check above.
# nc_run NAME FEATURE: builds and boots; prints "rc" (or "build" if the build failed).
nc_run() {
    if ! build "$1" "$2"; then
        echo build
        return
    fi
    set +e
    boot "$1"
    echo $?
    set -e
}
rc=$(nc_run nc-panic negative-control-panic)
if [ "$rc" = build ]; then
    fail "negative control panic: the build failed (log $OUT/build-nc-panic.log)"
elif [ "$rc" != 0 ] && grep -q '^fw: PANIC' "$OUT/nc-panic.out"; then
    pass "negative control panic: detected (exit status $rc, $(grep -m1 '^fw: PANIC' "$OUT/nc-panic.out"))"
else
    fail "negative control panic: not detected (exit status $rc)"
fi
rc=$(nc_run nc-hardfault negative-control-hardfault)
if [ "$rc" = build ]; then
    fail "negative control hardfault: the build failed (log $OUT/build-nc-hardfault.log)"
elif [ "$rc" != 0 ] && grep -q '^fw: HARDFAULT' "$OUT/nc-hardfault.out"; then
    pass "negative control hardfault: detected (exit status $rc, $(grep -m1 '^fw: HARDFAULT' "$OUT/nc-hardfault.out"))"
else
    fail "negative control hardfault: not detected (exit status $rc)"
fi
rc=$(nc_run nc-bitflip negative-control-bitflip)
if [ "$rc" = build ]; then
    fail "negative control bitflip: the build failed (log $OUT/build-nc-bitflip.log)"
elif [ "$rc" != 0 ]; then
    fail "negative control bitflip: the guest itself failed (exit status $rc)"
elif compare nc-bitflip "$DATA/expected_f32.txt"; then
    fail "negative control bitflip: the diff passed, so the comparison does not bite"
else
    pass "negative control bitflip: the diff fails as expected ($(grep -c '^>' "$OUT/nc-bitflip.diff") line differs: $(grep -m1 '^>' "$OUT/nc-bitflip.diff" | cut -c1-40)...)"
fi

echo "firmware-check: $passed passed, $failed failed ($((SECONDS - started)) s)"
[ "$failed" = 0 ]
