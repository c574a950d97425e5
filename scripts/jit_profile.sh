#!/usr/bin/env bash
# What lavapipe turned a shader into, and where its time goes.
#
#   scripts/jit_profile.sh OUTDIR COMMAND [ARGS...]
#   e.g. scripts/jit_profile.sh /tmp/jit ./build/tools/osop-bench --case gemm_nt --no-roofs --reps 20
#
# Mesa's release builds ignore GALLIVM_DEBUG/LP_DEBUG, so the machine code is read from
# the process itself: with address randomisation off the JIT code lands at the same
# addresses in every run, so
#   1. `perf record` samples the command (setarch -R);
#   2. gdb runs it again and, at every vkDestroyPipeline (the pipeline is still alive
#      then), dumps the anonymous executable mappings it has not dumped yet;
#   3. the dumps are disassembled and the samples that fall in them are summed per
#      256-byte block: OUTDIR/hot.txt lists the hottest blocks with their instructions.
# BLOCKS=N lists the N hottest blocks (default 8).
# Needs perf, gdb, objdump and python3 (Debian: linux-perf gdb binutils).
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 OUTDIR COMMAND [ARGS...]" >&2; exit 2; }
out=$1; shift
for tool in perf gdb objdump python3; do
  command -v "$tool" >/dev/null || { echo "$0: $tool is not installed" >&2; exit 1; }
done
mkdir -p "$out"
rm -f "$out"/jit_*.bin "$out"/jit_*.s

setarch -R perf record -q -o "$out/perf.data" -- "$@" >"$out/run.log" 2>&1

cat >"$out/dump.py" <<EOF
import gdb, os
gdb.execute("set pagination off")
gdb.execute("set breakpoint pending on")
seen = set()
class Dump(gdb.Breakpoint):
    # At every vkDestroyPipeline the pipeline being destroyed is still mapped: dump the
    # executable anonymous mappings (JIT code) not dumped yet, and go on.
    def stop(self):
        pid = gdb.selected_inferior().pid
        for line in open(f"/proc/{pid}/maps"):
            f = line.split()
            if 'x' in f[1] and len(f) < 6 and f[0] not in seen:
                seen.add(f[0])
                a, b = f[0].split('-')
                gdb.execute(f"dump binary memory $out/jit_{a}.bin 0x{a} 0x{b}")
        return False
Dump("vkDestroyPipeline")
gdb.execute("run")
EOF
gdb -q -batch -x "$out/dump.py" --args "$@" >"$out/gdb.log" 2>&1 || true

for f in "$out"/jit_*.bin; do
  [ -e "$f" ] || { echo "$0: no JIT code found (did the command create a pipeline?)" >&2; exit 1; }
  a=$(basename "$f" .bin); a=${a#jit_}
  objdump -D -b binary -m i386:x86-64 --adjust-vma=0x$a --no-show-raw-insn "$f" >"${f%.bin}.s"
done

perf script -i "$out/perf.data" -F ip 2>/dev/null | OUT="$out" BLOCKS="${BLOCKS:-8}" python3 -c '
import collections, glob, os, re, sys
out = os.environ["OUT"]
regions = []
for s in glob.glob(out + "/jit_*.s"):
    a = int(os.path.basename(s)[4:-2], 16)
    regions.append((a, a + os.path.getsize(s[:-2] + ".bin"), s))
ips = [int(l, 16) for l in sys.stdin.read().split()]
jit = [ip for ip in ips if any(a <= ip < b for a, b, _ in regions)]
blocks = collections.Counter(ip >> 8 for ip in jit)
with open(out + "/hot.txt", "w") as o:
    o.write(f"{len(ips)} samples, {len(jit)} in JIT code ({100.0 * len(jit) / max(1, len(ips)):.1f} %)\n")
    for blk, n in blocks.most_common(int(os.environ.get("BLOCKS", "8"))):
        lo, hi = blk << 8, (blk + 1) << 8
        o.write(f"\n== {lo:#x}-{hi:#x}: {n} samples, {100.0 * n / max(1, len(jit)):.1f} % of JIT\n")
        for a, b, s in regions:
            if a <= lo < b:
                for line in open(s):
                    m = re.match(r"\s*([0-9a-f]+):", line)
                    if m and lo <= int(m.group(1), 16) < hi: o.write(line)
'
head -1 "$out/hot.txt"
grep "^==" "$out/hot.txt"
echo "instructions of the hot blocks: $out/hot.txt; all JIT code: $out/jit_*.s"
