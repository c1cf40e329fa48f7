#!/usr/bin/env bash
# Embedded-readiness check of the `generated` crate: no std, no alloc, no reachable panic.
#
#   (a) sysroot check: `cargo check -p generated` against a sysroot holding only core and
#       compiler_builtins (any use of std or alloc, also by a dependency, is E0463);
#   (b) link probe: tests/nostd/probe_bin, a no_std/no_main x86_64-linux binary whose panic
#       handler calls an undefined symbol, so it links only if no panic is reachable from
#       `controller_f64::step` / `controller_f32::step`; it is then run (exit 0 expected);
#   (c) negative controls: each planted fault (features `negative-control-*` of
#       `generated`, forwarded by the probes) must make its check fail with the expected
#       message, so the checks are known to bite;
#   (d) thumbv7em-none-eabihf (Cortex-M4F), when `rustup target add` can get it: build
#       `generated` (in the workspace, and a copy of it outside it: the emitted crate is
#       self-contained, `cargo build --target thumbv7em-none-eabihf`), build tests/nostd/probe_lib as a staticlib and check with `nm -u` that
#       the panic marker is not undefined, link one image per precision with rust-lld
#       (no undefined symbols allowed) and report its size, plus the planted-panic control.
#       If the target cannot be had, one line "SKIP: ..." and no failure.
#
# One line PASS/FAIL per check (INFO/SKIP lines are not checks); exit 1 if any failed.
# Build logs: target/nostd-logs/. Separate target dirs (target/nostd-*) keep the main
# build cache intact. Needs only rustup's stable toolchain, the host target, cc and
# binutils (nm, size).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
HOST=x86_64-unknown-linux-gnu
THUMB=${NOSTD_THUMB_TARGET:-thumbv7em-none-eabihf} # override only to test the SKIP path
MARKER=generated_controller_has_a_reachable_panic
PROBES=tests/nostd/Cargo.toml
SYSROOT_DIR=target/nostd-sysroot
PROBE_DIR=target/nostd-probe
THUMB_DIR=target/nostd-thumb
LOGS=target/nostd-logs
mkdir -p "$LOGS"

passed=0
failed=0
pass() { echo "PASS: $*"; passed=$((passed + 1)); }
fail() { echo "FAIL: $*"; failed=$((failed + 1)); }
# Shows the end of a log after an unexpected result.
show() { sed -e 's/^/    | /' "$1" | tail -n 25; }

# run LOG CMD...: runs CMD with all output in LOG; returns CMD's exit status.
run() {
    local log=$1
    shift
    "$@" >"$log" 2>&1
}

# expect_fail NAME LOG PATTERN CMD...: CMD must fail and LOG must match PATTERN (grep -E).
expect_fail() {
    local name=$1 log=$2 pattern=$3
    shift 3
    if run "$log" "$@"; then
        fail "$name: the build succeeded, so the check does not bite"
    elif grep -qE "$pattern" "$log"; then
        pass "$name: fails as expected ($(grep -oE "$pattern" "$log" | head -n 1))"
    else
        fail "$name: failed, but without /$pattern/ (log $log)"
        show "$log"
    fi
}

# ---------------------------------------------------------------------------------------
# (a) Sysroot without std and alloc.
host_lib=$(rustc --print sysroot)/lib/rustlib/$HOST/lib
nostd_sysroot=$ROOT/$SYSROOT_DIR/sysroot
rm -rf "$nostd_sysroot"
mkdir -p "$nostd_sysroot/lib/rustlib/$HOST/lib"
# -p keeps the timestamps, so the cached check stays fresh between runs.
cp -p "$host_lib"/libcore-* "$host_lib"/libcompiler_builtins-* "$nostd_sysroot/lib/rustlib/$HOST/lib/"
sysroot_check() {
    # The explicit --target keeps RUSTFLAGS off build scripts and proc macros.
    RUSTFLAGS="${RUSTFLAGS:-} --sysroot=$nostd_sysroot" \
        cargo check -p generated --target "$HOST" --target-dir "$SYSROOT_DIR" "$@"
}
if run "$LOGS/sysroot.log" sysroot_check; then
    pass "sysroot check: generated builds against core + compiler_builtins only (no std, no alloc)"
else
    fail "sysroot check: generated needs more than core (log $LOGS/sysroot.log)"
    show "$LOGS/sysroot.log"
fi

# ---------------------------------------------------------------------------------------
# (b) no_main link probe, release (panic = "abort", fat LTO, one codegen unit).
probe_bin() {
    cargo build --release --manifest-path "$PROBES" -p probe_bin --target "$HOST" \
        --target-dir "$PROBE_DIR" "$@"
}
bin=$PROBE_DIR/$HOST/release/probe_bin
if run "$LOGS/probe_bin.log" probe_bin; then
    if "$bin"; then
        pass "link probe: no reachable panic from step and estimate (f64, f32); the probe runs (exit 0)"
    else
        fail "link probe: links, but the probe exited with $? (bit mask, see probe_bin/src/main.rs)"
    fi
else
    fail "link probe: probe_bin does not link (log $LOGS/probe_bin.log)"
    show "$LOGS/probe_bin.log"
fi

# ---------------------------------------------------------------------------------------
# (c) Negative controls: each must fail, with its own message.
undefined_marker="undefined (symbol|reference).*$MARKER"
expect_fail "negative control panic (link probe)" "$LOGS/nc-panic-bin.log" "$undefined_marker" \
    probe_bin --features negative-control-panic
expect_fail "negative control std (sysroot check)" "$LOGS/nc-std-sysroot.log" \
    "error\[E0463\]: can't find crate for .std." sysroot_check --features negative-control-std
expect_fail "negative control alloc (sysroot check)" "$LOGS/nc-alloc-sysroot.log" \
    "error\[E0463\]: can't find crate for .alloc." sysroot_check --features negative-control-alloc
expect_fail "negative control alloc (link probe)" "$LOGS/nc-alloc-bin.log" \
    "no global memory allocator found" probe_bin --features negative-control-alloc

# ---------------------------------------------------------------------------------------
# (d) Cortex-M4F cross-build, if the target can be had.
has_thumb() { [ -d "$(rustc --print sysroot)/lib/rustlib/$THUMB/lib" ]; }
skip_reason=
if ! has_thumb; then
    if ! command -v rustup >/dev/null; then
        skip_reason="target $THUMB is not installed and there is no rustup"
    elif ! timeout 180 rustup target add "$THUMB" >"$LOGS/rustup.log" 2>&1; then
        skip_reason="target $THUMB is not installed and \`rustup target add $THUMB\` failed (offline?)"
    elif ! has_thumb; then
        skip_reason="target $THUMB still missing after \`rustup target add\`"
    fi
fi
# An nm that can read ARM objects: binutils' usually can; else an LLVM one.
nm_tool=
size_tool=
if [ -z "$skip_reason" ]; then
    for t in nm llvm-nm rust-nm; do
        command -v "$t" >/dev/null && { nm_tool=$t; break; }
    done
    for t in size llvm-size rust-size; do
        command -v "$t" >/dev/null && { size_tool=$t; break; }
    done
    [ -n "$nm_tool" ] || skip_reason="no nm/llvm-nm to inspect the $THUMB staticlib"
fi

if [ -n "$skip_reason" ]; then
    echo "SKIP: $skip_reason; the $THUMB checks did not run"
else
    if run "$LOGS/thumb-generated.log" \
        cargo build -p generated --target "$THUMB" --target-dir "$THUMB_DIR"; then
        pass "cross-build: generated builds for $THUMB"
    else
        fail "cross-build: generated does not build for $THUMB (log $LOGS/thumb-generated.log)"
        show "$LOGS/thumb-generated.log"
    fi

    # The crate is self-contained (no dependencies, no workspace inheritance): a copy
    # outside this workspace builds on its own, as it would as a firmware project's path
    # dependency (`generator GRID --crate DIR` writes the same layout for any grid).
    standalone=$(mktemp -d)
    cp -r generated "$standalone/generated"
    if run "$LOGS/thumb-standalone.log" \
        cargo build --offline --manifest-path "$standalone/generated/Cargo.toml" \
        --target "$THUMB" --target-dir "$ROOT/$THUMB_DIR"; then
        pass "standalone crate: a copy of generated/ outside the workspace builds for $THUMB"
    else
        fail "standalone crate: a copy of generated/ does not build on its own (log $LOGS/thumb-standalone.log)"
        show "$LOGS/thumb-standalone.log"
    fi
    rm -rf "$standalone"

    probe_lib() {
        cargo build --release --manifest-path "$PROBES" -p probe_lib --target "$THUMB" \
            --target-dir "$PROBE_DIR" "$@"
    }
    lib=$PROBE_DIR/$THUMB/release/libprobe_lib.a
    # Some archive members (compiler_builtins) have no symbols: ignore nm's chatter.
    undefined() { "$nm_tool" -u "$1" 2>/dev/null | grep -cw "$MARKER" || true; }
    exported() { "$nm_tool" --defined-only "$1" 2>/dev/null | grep -cE " T probe_step_f(32|64)$" || true; }
    lld=$(rustc --print sysroot)/lib/rustlib/$HOST/bin/rust-lld
    # link_image PRECISION: a fully linked ARM image rooted at probe_step_<p> (lld refuses
    # undefined symbols, so core and compiler_builtins must supply everything).
    link_image() {
        "$lld" -flavor gnu --gc-sections -u "probe_step_$1" -e "probe_step_$1" \
            -o "$PROBE_DIR/$THUMB/release/probe_$1.elf" "$lib"
    }
    if ! run "$LOGS/probe_lib.log" probe_lib; then
        fail "staticlib probe: probe_lib does not build for $THUMB (log $LOGS/probe_lib.log)"
        show "$LOGS/probe_lib.log"
    elif [ "$(exported "$lib")" != 2 ]; then
        fail "staticlib probe: $nm_tool cannot read $lib, or probe_step_f32/_f64 are not exported"
    elif [ "$(undefined "$lib")" != 0 ]; then
        fail "staticlib probe: $MARKER is undefined in $lib: a panic is reachable on $THUMB"
    else
        pass "staticlib probe: no reachable panic on $THUMB ($nm_tool -u lists no $MARKER)"
        for p in f32 f64; do
            if [ ! -x "$lld" ]; then
                echo "INFO: no rust-lld at $lld; no $THUMB image or size for $p"
            elif run "$LOGS/link-$p.log" link_image "$p"; then
                elf=$PROBE_DIR/$THUMB/release/probe_$p.elf
                pass "image link: probe_step_$p links for $THUMB with no undefined symbols"
                soft=$("$nm_tool" "$elf" 2>/dev/null | grep -oE "__aeabi_d[a-z0-9]+" | sort -u | paste -sd ' ' || true)
                if [ -n "$size_tool" ]; then
                    # Berkeley format: text (incl. .rodata), data, bss.
                    read -r text data bss _ < <("$size_tool" "$elf" | tail -n 1)
                    echo "INFO: $THUMB probe_step_$p: text=$text data=$data bss=$bss bytes; soft-float f64 calls: ${soft:-none}"
                else
                    echo "INFO: $THUMB probe_step_$p: no size tool; soft-float f64 calls: ${soft:-none}"
                fi
            else
                fail "image link: probe_step_$p does not link for $THUMB (log $LOGS/link-$p.log)"
                show "$LOGS/link-$p.log"
            fi
        done
    fi

    # The planted panic must show up as an undefined marker.
    if ! run "$LOGS/nc-panic-lib.log" probe_lib --features negative-control-panic; then
        fail "negative control panic (staticlib): the build itself failed (log $LOGS/nc-panic-lib.log)"
        show "$LOGS/nc-panic-lib.log"
    elif [ "$(undefined "$lib")" != 0 ]; then
        pass "negative control panic (staticlib): fails as expected ($nm_tool -u lists $MARKER)"
    else
        fail "negative control panic (staticlib): $MARKER is not undefined, so the check does not bite"
    fi
fi

echo "nostd-check: $passed passed, $failed failed"
[ "$failed" = 0 ]
