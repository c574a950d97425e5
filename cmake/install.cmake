# `cmake --install build --prefix P`: the engine as a CMake package. A consumer writes
#   find_package(osop CONFIG REQUIRED)   # with CMAKE_PREFIX_PATH=P
#   target_link_libraries(app PRIVATE osop::osop)
# and gets the headers (P/include/osop), libosop.a with the SPIR-V of every kernel embedded
# (libosop_shaders.a), the tools (P/bin) and the shipped assets (P/share/osop/assets,
# osop_ASSETS_DIR in the config). tests/install builds tools/examples against such a copy.
include(CMakePackageConfigHelpers)
set(OSOP_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/osop)

install(TARGETS osop osop_shaders EXPORT osopTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/engine/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/osop FILES_MATCHING PATTERN "*.hpp")
install(EXPORT osopTargets NAMESPACE osop:: DESTINATION ${OSOP_CMAKE_DIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/assets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/osop/assets)

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/osopConfig.cmake.in ${PROJECT_BINARY_DIR}/osopConfig.cmake
                              INSTALL_DESTINATION ${OSOP_CMAKE_DIR} PATH_VARS CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/osopConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/osopConfig.cmake ${PROJECT_BINARY_DIR}/osopConfigVersion.cmake DESTINATION ${OSOP_CMAKE_DIR})
