#!/usr/bin/env bash
# The sanitizer pass: builds osop with clang, AddressSanitizer and UndefinedBehaviorSanitizer
# (float-cast-overflow included) and the libFuzzer harnesses, then runs the whole test
# suite there and every fuzzer for OSOP_FUZZ_SECONDS (default 60). Any sanitizer report,
# fuzzer crash, leak or over-cap allocation fails it. ctest runs it as the test `sanitize`
# (label slow); on its own:
#   scripts/sanitize.sh [BUILD_DIR]        (default build-sanitize)
# Exits 77 (ctest: skipped) when clang or its sanitizer runtimes are missing
# (Debian: clang libclang-rt-14-dev, installed by scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
DIR=${1:-build-sanitize}
SECONDS_PER_FUZZER=${OSOP_FUZZ_SECONDS:-60}

if ! command -v clang++ >/dev/null; then
  echo "sanitize: skipped: clang++ is not installed (apt-get install clang libclang-rt-14-dev)"
  exit 77
fi
RT=$(clang++ -print-resource-dir)/lib/linux
for lib in asan ubsan_standalone fuzzer; do
  if ! ls "$RT"/libclang_rt.$lib-*.a >/dev/null 2>&1; then
    echo "sanitize: skipped: clang's $lib runtime is missing in $RT (apt-get install libclang-rt-14-dev)"
    exit 77
  fi
done

SYMBOLIZER=$(dirname "$(readlink -f "$(command -v clang++)")")/llvm-symbolizer
[[ -x $SYMBOLIZER ]] && export ASAN_SYMBOLIZER_PATH=$SYMBOLIZER

# Reports abort the process; leaks are reported except the Vulkan validation layer's own
# (tests/sanitize/lsan.supp says which and why).
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export LSAN_OPTIONS=suppressions=$SRC/tests/sanitize/lsan.supp:print_suppressions=0
# lavapipe allocates a table once per process (under pthread_once, 128 bytes) and the Vulkan
# loader unloads the driver at vkDestroyInstance, so at exit LeakSanitizer finds the table
# unreachable from an unmapped "<unknown module>" that no suppression can name (Mesa
# 22.3.6-1+deb12u2; every process that made a device failed). Preloading the driver keeps
# it mapped for the whole process, and the table reachable from its globals (the tests'
# processes only: not the compiler's, whose LLVM differs from the driver's).
LVP=$(sed -n 's/.*"library_path": *"\([^"]*\)".*/\1/p' /usr/share/vulkan/icd.d/lvp_icd.*.json 2>/dev/null | head -1 || true)
PRELOAD=${LD_PRELOAD:-}
if [[ -n $LVP && -f $LVP ]]; then PRELOAD=$LVP${PRELOAD:+:$PRELOAD}; fi

echo "== sanitize: configuring and building $DIR (clang, ASan + UBSan, libFuzzer harnesses)"
# No Python module here: an extension built with ASan cannot load into a python without its runtime.
cmake -S "$SRC" -B "$DIR" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DOSOP_SANITIZE=ON -DOSOP_FUZZ=ON -DOSOP_BUILD_BENCH=OFF \
  -DOSOP_BUILD_PYTHON=OFF \
  -DOSOP_FUZZ_SECONDS="$SECONDS_PER_FUZZER" >/dev/null
cmake --build "$DIR" -j"$(nproc)"
echo "== sanitize: the test suite and ${SECONDS_PER_FUZZER} s of each fuzzer under ASan + UBSan"
LD_PRELOAD=$PRELOAD ctest --test-dir "$DIR" --output-on-failure -j"$(nproc)"
