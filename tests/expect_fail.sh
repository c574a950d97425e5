#!/bin/sh
# expect_fail.sh PATTERN COMMAND...: passes when COMMAND exits non-zero and its output
# (stdout + stderr) contains PATTERN (grep -E) — a bad input must fail, and say why.
pattern="$1"
shift
out=$("$@" 2>&1)
code=$?
echo "$out"
if [ "$code" -eq 0 ]; then echo "expect_fail: the command succeeded (exit 0)"; exit 1; fi
echo "$out" | grep -Eq -e "$pattern" || { echo "expect_fail: output lacks /$pattern/"; exit 1; }
exit 0
