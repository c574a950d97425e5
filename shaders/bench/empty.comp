#version 450
// Does nothing: osop-bench times dispatch overhead with it.
// Bindings: 0 = any buffer (unused). Grid: any.
layout(local_size_x_id = 0) in;
layout(binding = 0) readonly buffer Unused { uint unused[]; };
void main() {}
