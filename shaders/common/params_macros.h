// Lets one header declare a push-constant block for GLSL and the identical struct for C++.
//   OSOP_PARAMS(GemmParams) { uint M; float alpha; } OSOP_PARAMS_END(GemmParams)
// GLSL:  layout(push_constant) uniform GemmParams { ... } pc;
// C++:   namespace osop::shader { struct GemmParams { ... }; }  (+ size and layout checks)
// Members are 4-byte scalars only, so the std430 and C++ layouts agree.
#ifdef __cplusplus
#pragma once
#include <cstdint>
#include <type_traits>
#define OSOP_PARAMS_BEGIN namespace osop::shader { using uint = uint32_t;
#define OSOP_PARAMS(Name) struct Name
#define OSOP_PARAMS_END(Name)                                                       \
  ;                                                                                 \
  static_assert(sizeof(Name) <= 128, #Name " exceeds the 128-byte push-constant minimum"); \
  static_assert(std::is_trivially_copyable_v<Name>);
#define OSOP_PARAMS_FINISH }
#else
#define OSOP_PARAMS_BEGIN
#define OSOP_PARAMS(Name) layout(push_constant) uniform Name
#define OSOP_PARAMS_END(Name) pc;
#define OSOP_PARAMS_FINISH
#endif
