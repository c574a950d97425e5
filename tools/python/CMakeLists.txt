# The Python module `osop` (pybind11), written to build/python/ so that
#   PYTHONPATH=build/python python3 -c "import osop"
# works from the build (docs/python.md); tests/python runs its pytest suite under ctest.
# NO_EXTRAS: no LTO (GCC 12 prints a -Wstringop-overflow false positive through it; nothing hot runs in this file)
pybind11_add_module(osop_python NO_EXTRAS osop_python.cpp)
set_target_properties(osop_python PROPERTIES OUTPUT_NAME osop LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
target_compile_definitions(osop_python PRIVATE OSOP_VERSION="${PROJECT_VERSION}")
target_link_libraries(osop_python PRIVATE osop_tool_options)
