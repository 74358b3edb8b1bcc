// Marks the holes of a level's checkerboard border band in the stencil buffer (the colour and
// depth writes are masked off): a fragment survives when it lies in the outer band and its wall
// cell is odd. Pixel (i, j) of the image (j counted from the top) is wall cell
// (floor(x / s) + i, floor(y / s) + j); `cell_parity` is the parity of floor(x / s) + floor(y / s).
uniform ivec4 inner_rect;  // the band's inside in GL pixel coordinates: x0, y0, x1, y1 (exclusive)
uniform int image_height;
uniform int cell_parity;

void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  bool inside = p.x >= inner_rect.x && p.y >= inner_rect.y && p.x < inner_rect.z &&
                p.y < inner_rect.w;
  int row_from_top = image_height - 1 - p.y;
  bool drawn_cell = ((p.x + row_from_top + cell_parity) & 1) == 0;
  if (inside || drawn_cell) discard;
}
