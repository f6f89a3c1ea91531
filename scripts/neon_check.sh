#!/usr/bin/env bash
# The NEON lanes on an x86-64 machine: the C core as setup.py builds it for
# an aarch64 wheel, and tests/c/test_core.c linked to it, checked and run
# under qemu-user. `make neon-check` builds build/aarch64/libunicycle_core.a
# and build/aarch64/test_core and calls this.
#
#   0. the library holds the NEON lanes and not the x86 ones (setup.py's pick)
#   1. no fused multiply-add anywhere in the library or the test binary (GCC
#      contracts a*b+c to FMA on aarch64 unless told not to: -ffp-contract=off,
#      or ISO C mode)
#   2. the NEON group step is vector code (.2d instructions)
#   3. the C tests (less the interrupt tests) on the default path (NEON), forced scalar,
#      and a path aarch64 lacks (avx512: NEON used, a line on stderr)
#   4. the lane states against the x86-64 build (build/test_core): the same
#      bits? Not part of the contract (the assembly calls libm's sin, cos and
#      atan2, which may differ between libms), so reported, not failed.
# Timings under qemu mean nothing: it translates every instruction.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-build/aarch64/test_core}
LIB=${LIB:-build/aarch64/libunicycle_core.a}
AR=${AR:-aarch64-linux-gnu-ar}
X86=${X86:-build/test_core}
QEMU=${QEMU:-qemu-aarch64}
OBJDUMP=${OBJDUMP:-aarch64-linux-gnu-objdump}

echo "== 0. the lane sources in $LIB"
members=$("$AR" t "$LIB")
echo "  " $(grep lanes <<<"$members")
grep -qx lanes_neon.o <<<"$members" && ! grep -q "lanes_avx" <<<"$members"

echo "== 1. fused multiply-adds in $LIB and $BIN"
dis=$("$OBJDUMP" -d --no-show-raw-insn "$BIN")
for f in "$LIB" "$BIN"; do
  nfma=$("$OBJDUMP" -d --no-show-raw-insn "$f" | grep -cE $'\t(fmadd|fmsub|fnmadd|fnmsub|fmla|fmls)\t' || true)
  echo "   $f: $nfma fmadd/fmsub/fnmadd/fnmsub/fmla/fmls instructions"
  [ "$nfma" -eq 0 ]
done

echo "== 2. the NEON lanes are vector code"
group=$(awk '/<ucl2_[a-z_0-9]+>:/,/^$/' <<<"$dis")
nvec=$(grep -cE 'v[0-9]+\.2d' <<<"$group" || true)
echo "   $nvec instructions on v.2d registers in ucl2_* (the 2-lane functions)"
[ "$nvec" -gt 1000 ]

echo "== 3. the C tests under $QEMU"
# less the interrupt tests: they step 4096-env batches and plan solves to and past a poll
# (pool.c, batch.c, plan_kkt.c: no lane code); a run under qemu takes 7.6 min with them, 7 s
# without
export UC_TEST_SKIP=interrupt,interrupt_differentiable,plan_interrupt_handoff
for isa in "" scalar; do
  out=$(UNICYCLE_ISA=$isa "$QEMU" "$BIN")
  grep -E "FAIL|batch path|checks" <<<"$out" | sed 's/^/   /'
  grep -q "batch path: ${isa:-neon}," <<<"$out"
  grep -q " 0 failed" <<<"$out"
done
err=$(UNICYCLE_ISA=avx512 "$QEMU" "$BIN" isa_dispatch 2>&1 >/dev/null)
echo "   UNICYCLE_ISA=avx512: $err"
grep -q "UNICYCLE_ISA=avx512 is not a path of this build and CPU; using neon" <<<"$err"
UNICYCLE_ISA=avx512 "$QEMU" "$BIN" isa_dispatch 2>/dev/null | grep -q " 0 failed"

echo "== 4. the same bits as x86-64?"
arm=$("$QEMU" "$BIN" batch_lanes | grep FNV)
if [ -x "$X86" ]; then
  x86=$("$X86" batch_lanes | grep FNV)
  echo "   aarch64 neon:    ${arm# *}"
  echo "   x86-64 (native): ${x86# *}"
  [ "$arm" = "$x86" ] && echo "   identical" || echo "   DIFFERENT (libm; not part of the contract)"
else
  echo "   $X86 not built (make build/test_core): not compared"
fi
echo "neon-check: passed"
