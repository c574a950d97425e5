// Splitting a flat index into (column, row) without integer division: lavapipe (LLVM on
// x86) has no vector integer divide and scalarises `/` and `%` lane by lane, which cost
// more than the whole inner loop of a small convolution (docs/lavapipe.md). A float
// reciprocal gives the row, one correction step makes it exact for every p < 2^24.
uvec2 split_index(uint p, uint w) {
  int y = int((float(p) + 0.5) * (1.0 / float(w)));
  int x = int(p) - y * int(w);
  if (x < 0) {
    y -= 1;
    x += int(w);
  } else if (x >= int(w)) {
    y += 1;
    x -= int(w);
  }
  return uvec2(x, y);
}
