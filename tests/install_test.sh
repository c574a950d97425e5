#!/usr/bin/env bash
# The installable package (ctest: install): `cmake --install` of this build into a fresh
# prefix, then tools/examples configured and built on its own against that copy with
# find_package(osop), and run: on the LM-O driller when ../shared/data is there (it must
# find an instance), else just its usage message. The installed `osop` runs too.
#   tests/install_test.sh BUILD_DIR SOURCE_DIR SHARED_DATA
set -euo pipefail
BUILD=$1 SRC=$2 DATA=$3
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
cmake --install "$BUILD" --prefix "$WORK/prefix" >/dev/null
test -f "$WORK/prefix/lib/cmake/osop/osopConfig.cmake"
test -f "$WORK/prefix/include/osop/pipeline/estimator.hpp"
test -f "$WORK/prefix/share/osop/assets/weights/osop.safetensors"
"$WORK/prefix/bin/osop" devices
cmake -S "$SRC/tools/examples" -B "$WORK/example" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$WORK/prefix" >/dev/null
cmake --build "$WORK/example" -j2 >/dev/null
EXAMPLE="$WORK/example/osop-example"
if "$EXAMPLE" 2>"$WORK/usage.txt"; then echo "install test: the example ran without arguments" >&2; exit 1; fi
grep -q "usage:" "$WORK/usage.txt"
FRAME="$DATA/lmo/test/000002/rgb/000003.png"
if [[ -f "$FRAME" ]]; then
  cp "$DATA/lmo/models/obj_000008.ply" "$WORK/driller.ply"
  "$EXAMPLE" "$WORK/driller.ply" "$FRAME" 572.4114 573.57043 325.2611 242.04899 42 6 | tee "$WORK/out.txt"
  grep -q "^score " "$WORK/out.txt"
else
  echo "install test: LM-O is not at $DATA; the example's run on a real frame was skipped"
fi
echo "install test: passed (prefix $WORK/prefix)"
