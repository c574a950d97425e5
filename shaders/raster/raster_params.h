// Push constants of raster/raster_depth.comp and raster/raster_resolve.comp, shared with
// engine/render/rasterizer.cpp.
#include "../common/params_macros.h"
OSOP_PARAMS_BEGIN
OSOP_PARAMS(RasterParams) {
  uint width;
  uint height;
  uint views;           // views in this batch
  uint instances;       // instances per view
  uint instance;        // raster_depth: the instance this dispatch draws
  uint face_offset;     // raster_depth: first face of its mesh
  uint face_count;      // raster_depth: faces of its mesh
  float near_mm;        // near plane (camera z, mm)
  float light_x;        // resolve: direction towards the light, camera frame (unit)
  float light_y;
  float light_z;
  float ambient;
  float diffuse;
  float specular;
  float shininess;
  uint cull_backfaces;  // raster_depth: 1 = skip triangles facing away from the camera
  uint tile;            // raster_depth: side of the screen tiles, px (grid z = tile index)
  uint tiles_x;         // raster_depth: tiles per row
}
OSOP_PARAMS_END(RasterParams)
OSOP_PARAMS_FINISH
