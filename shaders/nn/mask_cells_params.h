// Push constants of nn/mask_cells.comp, shared with engine/nets/stage2.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(MaskCellsParams) {
  uint side;    // mask side, px (a multiple of cells)
  uint cells;   // descriptor cells per side
  uint dim;     // floats per cell
  uint offset;  // first descriptor element
}
OSOP_PARAMS_END(MaskCellsParams)
OSOP_PARAMS_FINISH
