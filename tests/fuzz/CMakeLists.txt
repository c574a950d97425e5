# libFuzzer harnesses for every reader of outside bytes (clang; configure with
# -DOSOP_FUZZ=ON, normally through scripts/sanitize.sh, which adds ASan + UBSan).
# `make_seeds` writes a seed corpus with osop's own writers; each fuzz.<reader> test runs
# its harness for OSOP_FUZZ_SECONDS on a fresh corpus grown from those seeds, with the
# memory an input may take capped at 2 GB (issue 14: no input under 1 MB may allocate more).
set(OSOP_FUZZ_SECONDS 60 CACHE STRING "seconds each fuzz.<reader> test fuzzes")
set(OSOP_FUZZ_READERS ply obj gltf image tflite safetensors template_bank bop_json bop_csv)

add_executable(make_seeds make_seeds.cpp)
target_link_libraries(make_seeds PRIVATE osop TinyGLTF::TinyGLTF)
target_include_directories(make_seeds PRIVATE ${FLATBUFFERS_INCLUDE_DIR})

set(_corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_test(NAME fuzz.seeds COMMAND ${CMAKE_COMMAND} -E rm -rf ${_corpus})
add_test(NAME fuzz.make_seeds COMMAND make_seeds ${_corpus}/seeds)
set_tests_properties(fuzz.seeds PROPERTIES FIXTURES_SETUP fuzz_seeds LABELS fuzz)
set_tests_properties(fuzz.make_seeds PROPERTIES FIXTURES_SETUP fuzz_seeds DEPENDS fuzz.seeds LABELS fuzz)

foreach(reader IN LISTS OSOP_FUZZ_READERS)
  add_executable(fuzz_${reader} fuzz_${reader}.cpp)
  target_link_libraries(fuzz_${reader} PRIVATE osop)
  target_link_options(fuzz_${reader} PRIVATE -fsanitize=fuzzer)
  # New inputs go to grown/<reader> (the seeds stay as made); a crashing input is kept as
  # crash-* beside it, and the test fails.
  add_test(NAME fuzz.${reader}
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:fuzz_${reader}>
                   ${_corpus}/grown/${reader} ${_corpus}/seeds/${reader} ${OSOP_FUZZ_SECONDS})
  set_tests_properties(fuzz.${reader} PROPERTIES FIXTURES_REQUIRED fuzz_seeds LABELS fuzz TIMEOUT 900)
endforeach()
