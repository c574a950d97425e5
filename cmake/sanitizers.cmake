# Sanitizer and fuzzing builds (scripts/sanitize.sh configures both, with clang).
#   OSOP_SANITIZE  AddressSanitizer + UndefinedBehaviorSanitizer, float-cast-overflow
#                  included (GCC's and clang's `undefined` leave it out); every report
#                  aborts, so a test that triggers one fails.
#   OSOP_FUZZ      the libFuzzer harnesses of tests/fuzz (clang only); all code gets the
#                  coverage instrumentation libFuzzer steers by.
option(OSOP_SANITIZE "Build with ASan + UBSan (incl. float-cast-overflow)" OFF)
option(OSOP_FUZZ "Build the libFuzzer harnesses (clang)" OFF)
if(OSOP_SANITIZE)
  set(_san -fsanitize=address,undefined,float-cast-overflow)
  add_compile_options(${_san} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(${_san})
endif()
if(OSOP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "OSOP_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
