# ctest suites. Every kernel is checked against an Eigen reference accumulated in double
# on seeded random inputs with odd sizes; the whole suite runs under the Khronos
# validation layer with synchronization validation, and a test fails on any validation
# warning or error it causes (see vk_fixture.hpp).
find_package(GTest REQUIRED)
include(GoogleTest)

add_library(osop_test_support STATIC vk_fixture.cpp)
target_link_libraries(osop_test_support PUBLIC osop GTest::gtest Eigen3::Eigen)

# OSOP_TUNE=0: tests use the built-in GEMM tiles (tuning changes speed only; GemmTuning tests
# tune in a folder of their own).
set(OSOP_TEST_ENV "OSOP_VALIDATION=1;OSOP_TUNE=0")

function(osop_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE osop_test_support GTest::gtest_main)
  gtest_discover_tests(${name} PROPERTIES ENVIRONMENT "${OSOP_TEST_ENV}" DISCOVERY_TIMEOUT 60)
endfunction()

osop_test(test_runtime)
osop_test(test_progress)
osop_test(test_image)
osop_test(test_gemm)
osop_test(test_correlation)
# The same kernels with every binding capped at 1 MiB (the test sets
# OSOP_MAX_BUFFER_RANGE itself): the tensor-splitting paths on small, fast shapes. The
# real >128 MiB case is in test_correlation.
osop_test(test_split)

# Command-line errors: unknown device, and no Vulkan driver at all.
add_test(NAME cli.unknown_device
         COMMAND ${CMAKE_COMMAND} -E env OSOP_DEVICE=no-such-gpu $<TARGET_FILE:osop_cli> devices)
set_tests_properties(cli.unknown_device PROPERTIES WILL_FAIL TRUE)
add_test(NAME cli.unknown_device_message
         COMMAND ${CMAKE_COMMAND} -E env OSOP_DEVICE=no-such-gpu $<TARGET_FILE:osop_cli> devices)
set_tests_properties(cli.unknown_device_message PROPERTIES
                     PASS_REGULAR_EXPRESSION "OSOP_DEVICE='no-such-gpu' matches no Vulkan device")
add_test(NAME cli.no_driver_message
         COMMAND ${CMAKE_COMMAND} -E env VK_ICD_FILENAMES=/nonexistent.json
                 VK_DRIVER_FILES=/nonexistent.json $<TARGET_FILE:osop_cli> devices)
set_tests_properties(cli.no_driver_message PROPERTIES
                     PASS_REGULAR_EXPRESSION "no Vulkan device found.*mesa-vulkan-drivers")
add_test(NAME cli.devices COMMAND $<TARGET_FILE:osop_cli> devices)
set_tests_properties(cli.devices PROPERTIES PASS_REGULAR_EXPRESSION "\\* \\[0\\]")

# Mesh loading (reads ../shared/data when present; skips those cases otherwise).
add_executable(test_mesh test_mesh.cpp)
target_link_libraries(test_mesh PRIVATE osop GTest::gtest_main TinyGLTF::TinyGLTF)
find_package(nlohmann_json 3 REQUIRED)
target_link_libraries(test_mesh PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_mesh PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
gtest_discover_tests(test_mesh PROPERTIES ENVIRONMENT "OSOP_TUNE=0" DISCOVERY_TIMEOUT 60)

# The compute rasterizer (exact cases; LM-O bbox_obj when ../shared/data is present).
osop_test(test_raster)
target_link_libraries(test_raster PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_raster PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")

# View sampling, onboarding and the TemplateBank cache.
osop_test(test_onboarding)
target_compile_definitions(test_onboarding PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}" OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")

add_test(NAME cli.onboard_missing_model
         COMMAND $<TARGET_FILE:osop_cli> onboard /nonexistent/model.ply --out ${CMAKE_CURRENT_BINARY_DIR}/bank_missing)
set_tests_properties(cli.onboard_missing_model PROPERTIES
                     PASS_REGULAR_EXPRESSION "model file '/nonexistent/model.ply' does not exist")
# A model in metres read as millimetres: a warning that names the fix (YCB meshes are in m).
add_test(NAME cli.onboard_metre_model_hint
         COMMAND $<TARGET_FILE:osop_cli> onboard ${OSOP_SHARED_DATA}/ycb/062_dice/textured.obj --out ${CMAKE_CURRENT_BINARY_DIR}/dice_mm
                 --views 12 --inplane 1 --force)
set_tests_properties(cli.onboard_metre_model_hint PROPERTIES PASS_REGULAR_EXPRESSION "pass --units m or --units cm"
                     SKIP_REGULAR_EXPRESSION "does not exist")
add_test(NAME cli.onboard_bad_units
         COMMAND $<TARGET_FILE:osop_cli> onboard x.ply --out /tmp/x --units furlongs)
set_tests_properties(cli.onboard_bad_units PROPERTIES WILL_FAIL TRUE)

# Synthetic BOP scenes.
osop_test(test_synth)
target_link_libraries(test_synth PRIVATE nlohmann_json::nlohmann_json PkgConfig::XXHASH)

# BOP evaluation (reproduces the BOP toolkit on LM-O when ../shared/data is present).
add_executable(test_eval test_eval.cpp)
target_link_libraries(test_eval PRIVATE osop GTest::gtest_main)
target_compile_definitions(test_eval PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
gtest_discover_tests(test_eval PROPERTIES ENVIRONMENT "OSOP_TUNE=0" DISCOVERY_TIMEOUT 60)

add_test(NAME cli.eval_lmo
         COMMAND $<TARGET_FILE:osop_cli> eval --dataset ${OSOP_SHARED_DATA}/lmo
                 --results ${OSOP_SHARED_DATA}/results/results_lmo-test.csv)
set_tests_properties(cli.eval_lmo PROPERTIES PASS_REGULAR_EXPRESSION "AR_MSSD  0.619178"
                     SKIP_REGULAR_EXPRESSION "cannot open")
add_test(NAME cli.eval_missing_results
         COMMAND $<TARGET_FILE:osop_cli> eval --dataset /nonexistent --results /nonexistent/r.csv)
set_tests_properties(cli.eval_missing_results PROPERTIES PASS_REGULAR_EXPRESSION "cannot open results '/nonexistent/r.csv'")

# Pose solvers and ICP.
osop_test(test_solvers)
target_compile_definitions(test_solvers PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")

# Network operators.
osop_test(test_nn)

# TFLite import: the reader's refusals, MobileNetV2's operators, the pretrained files
# (ImageNet top-1, DeepLab's dog mask; skip without ../shared/data/pretrained).
osop_test(test_tflite)
target_compile_definitions(test_tflite PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}")
target_include_directories(test_tflite PRIVATE ${FLATBUFFERS_INCLUDE_DIR})

# osop classify as a user runs it: the three check photos' expected top-1, and a file that
# is not a TFLite model refused by name (skipped without ../shared/data/pretrained).
set(_pre ${OSOP_SHARED_DATA}/pretrained)
if(EXISTS ${_pre}/mobilenet_v2_1.0_224_quant.tflite)
  add_test(NAME cli.classify_check_photos
           COMMAND $<TARGET_FILE:osop_cli> classify --top 1 --tflite ${_pre}/tf2_mobilenet_v2_1.0_224_ptq.tflite
                   ${_pre}/cat.bmp ${_pre}/grace_hopper.bmp ${_pre}/bird.bmp)
  set_tests_properties(cli.classify_check_photos PROPERTIES
                       PASS_REGULAR_EXPRESSION "Egyptian cat[^\n]*\n[^\n]*\n  1\. military uniform[^\n]*\n[^\n]*\n  1\. chickadee")
  add_test(NAME cli.classify_not_a_model COMMAND $<TARGET_FILE:osop_cli> classify --tflite ${_pre}/cat.bmp ${_pre}/cat.bmp)
  set_tests_properties(cli.classify_not_a_model PROPERTIES PASS_REGULAR_EXPRESSION "cat.bmp: not a TFLite model")
endif()

# Weight files.
add_executable(test_weights test_weights.cpp)
target_link_libraries(test_weights PRIVATE osop GTest::gtest_main)
gtest_discover_tests(test_weights PROPERTIES ENVIRONMENT "OSOP_TUNE=0" DISCOVERY_TIMEOUT 60)

# The engine's networks against the trainer's stored input/output pair (assets/weights).
osop_test(test_nets)
target_compile_definitions(test_nets PRIVATE OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
# Stage 2's trained cell head on the host (no device): formula, identity start, shipped pair.
add_executable(test_cell_head test_cell_head.cpp)
target_link_libraries(test_cell_head PRIVATE osop GTest::gtest_main)
target_compile_definitions(test_cell_head PRIVATE OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
gtest_discover_tests(test_cell_head DISCOVERY_TIMEOUT 60)
# The untrained stage 3: grid matching and alignment on the host, cosines on the device.
osop_test(test_pretrained_matches)
target_compile_definitions(test_pretrained_matches PRIVATE OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
# With the trainer built: freshly initialised networks (random batch-norm statistics, so
# the folding is exercised) exported by libtorch, then the same parity check on them.
if(OSOP_BUILD_TRAINER)
  set(_parity_dir ${CMAKE_CURRENT_BINARY_DIR}/parity)
  add_test(NAME trainer.parity_export
           COMMAND $<TARGET_FILE:osop-train> --pretrained ${PROJECT_SOURCE_DIR}/assets/pretrained/mobilenet_v2_imagenet.safetensors
                   parity --random --weights ${_parity_dir}/w.safetensors --out ${_parity_dir}/p.safetensors
                   --cells-parity ${_parity_dir}/cells.safetensors)
  set_tests_properties(trainer.parity_export PROPERTIES FIXTURES_SETUP trainer_parity)
  add_test(NAME trainer.parity_engine COMMAND test_nets --gtest_filter=NetsTest.EngineMatchesTrainer)
  set_tests_properties(trainer.parity_engine PROPERTIES FIXTURES_REQUIRED trainer_parity
                       ENVIRONMENT "OSOP_NETS_WEIGHTS=${_parity_dir}/w.safetensors;OSOP_NETS_PARITY=${_parity_dir}/p.safetensors")
  add_test(NAME trainer.parity_cell_head COMMAND test_cell_head --gtest_filter=CellHead.HeadMatchesTheTrainer)
  set_tests_properties(trainer.parity_cell_head PROPERTIES FIXTURES_REQUIRED trainer_parity
                       ENVIRONMENT "OSOP_NETS_WEIGHTS=${_parity_dir}/w.safetensors;OSOP_CELLS_PARITY=${_parity_dir}/cells.safetensors")
  add_test(NAME trainer.parity_stage1m COMMAND test_nets --gtest_filter=NetsTest.PretrainedStage1MatchesTrainer)
  set_tests_properties(trainer.parity_stage1m PROPERTIES FIXTURES_REQUIRED trainer_parity
                       ENVIRONMENT "OSOP_NETS_WEIGHTS=${_parity_dir}/w.safetensors;OSOP_NETS_PARITY_S1M=${_parity_dir}/p.safetensors")
  # Stage-1 scenes follow their options: every target absent, then (the same run folder,
  # other options, so rendered anew rather than reloaded) none absent.
  file(MAKE_DIRECTORY ${_parity_dir}/no_meshes)  # procedural objects only; one photo (assets/demo)
  set(_scenes_args data --run ${_parity_dir}/scenes --objects ${_parity_dir}/no_meshes --procedural 8 --backgrounds ${PROJECT_SOURCE_DIR}/assets/demo
                   --pairs 16 --val-pairs 16 --scenes 32 --val-scenes 16 --scene-distractors 5)
  add_test(NAME trainer.scenes_all_absent COMMAND osop-train ${_scenes_args} --scene-target-absent 0.9 --scene-distractor-share 0)
  set_tests_properties(trainer.scenes_all_absent PROPERTIES FIXTURES_SETUP trainer_scenes
                       PASS_REGULAR_EXPRESSION "scenes: 32, the target absent from ([7-9][0-9]|100)\\.[0-9] %")
  add_test(NAME trainer.scenes_none_absent COMMAND osop-train ${_scenes_args} --scene-target-absent 0 --scene-touching 1)
  set_tests_properties(trainer.scenes_none_absent PROPERTIES FIXTURES_REQUIRED trainer_scenes
                       PASS_REGULAR_EXPRESSION "scenes: 32, the target absent from 0\\.0 %")
  # The pretrained MobileNetV2: a fresh pair from the trainer's libtorch module, then the engine.
  add_test(NAME trainer.mobilenet_parity_export
           COMMAND $<TARGET_FILE:osop-train> parity-mobilenet --weights ${PROJECT_SOURCE_DIR}/assets/pretrained/mobilenet_v2_imagenet.safetensors
                   --out ${_parity_dir}/mnv2.safetensors)
  set_tests_properties(trainer.mobilenet_parity_export PROPERTIES FIXTURES_SETUP trainer_mnv2_parity)
  add_test(NAME trainer.mobilenet_parity_engine COMMAND test_nets --gtest_filter=MobileNetV2Parity.*)
  set_tests_properties(trainer.mobilenet_parity_engine PROPERTIES FIXTURES_REQUIRED trainer_mnv2_parity
                       ENVIRONMENT "OSOP_VALIDATION=1;OSOP_MNV2_PARITY=${_parity_dir}/mnv2.safetensors")
endif()

# ONNX node test vectors (Debian's libonnx-testdata) through osop's operators.
add_executable(test_onnx test_onnx.cpp onnx_reader.cpp)
target_link_libraries(test_onnx PRIVATE osop_test_support GTest::gtest_main)
gtest_discover_tests(test_onnx PROPERTIES ENVIRONMENT "${OSOP_TEST_ENV}" DISCOVERY_TIMEOUT 60)

# The estimator end to end (an LM-O object in a synthetic RGB-D scene; skips without
# ../shared/data) and its input errors.
osop_test(test_pipeline)
target_compile_definitions(test_pipeline PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}" OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
# The end-to-end accuracy case (the estimator's acceptance test): in the default run;
# also labelled `accuracy` so that ctest -L accuracy runs it alone.
add_executable(test_accuracy test_accuracy.cpp)
target_link_libraries(test_accuracy PRIVATE osop_test_support GTest::gtest_main)
target_compile_definitions(test_accuracy PRIVATE OSOP_SHARED_DATA="${OSOP_SHARED_DATA}" OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
gtest_discover_tests(test_accuracy PROPERTIES ENVIRONMENT "${OSOP_TEST_ENV}" LABELS accuracy DISCOVERY_TIMEOUT 60)

# A 2048 x 2048 synthetic image (4.2 M pixels: past lavapipe's 65,535 workgroups in one
# dimension, split by the recorder) renders.
add_test(NAME cli.synth_2048
         COMMAND $<TARGET_FILE:osop_cli> synth --models ${PROJECT_SOURCE_DIR}/assets/demo --out ${CMAKE_CURRENT_BINARY_DIR}/synth_2048
                 --images 1 --width 2048 --height 2048)
set_tests_properties(cli.synth_2048 PROPERTIES PASS_REGULAR_EXPRESSION "wrote 1 images")

# osop estimate with bad inputs: each must exit non-zero naming the input and the problem.
set(_cli ${CMAKE_CURRENT_BINARY_DIR}/cli_inputs)
add_test(NAME cli.estimate_inputs_setup
         COMMAND $<TARGET_FILE:osop_cli> synth --models ${PROJECT_SOURCE_DIR}/assets/demo --out ${_cli} --images 1 --width 160 --height 120)
set_tests_properties(cli.estimate_inputs_setup PROPERTIES FIXTURES_SETUP cli_inputs)
set(_img ${_cli}/test/000000/rgb/000000.png)
set(_model ${PROJECT_SOURCE_DIR}/assets/demo/demo_object.obj)
set(_fail ${CMAKE_CURRENT_SOURCE_DIR}/expect_fail.sh)
add_test(NAME cli.estimate_missing_model
         COMMAND ${_fail} "model file '/nonexistent/model.ply' does not exist"
                 $<TARGET_FILE:osop_cli> estimate --model /nonexistent/model.ply --rgb ${_img} --K 150,150,80,60)
add_test(NAME cli.estimate_unreadable_image
         COMMAND ${_fail} "/nonexistent/image.png"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb /nonexistent/image.png --K 150,150,80,60)
add_test(NAME cli.estimate_K_does_not_fit
         COMMAND ${_fail} "principal point .* outside the 160x120 image"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --K 500,500,320,240)
add_test(NAME cli.estimate_depth_of_another_size
         COMMAND ${_fail} "depth map .* is 160x120 but the image is 80x60"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_cli}/small.png --depth ${_cli}/test/000000/depth/000000.png --K 75,75,40,30)
# Depth mistakes (they were accepted silently before): a zero scale, a colour image given
# as depth, ICP without depth.
add_test(NAME cli.estimate_depth_scale_zero
         COMMAND ${_fail} "the depth scale must be a positive number"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --depth ${_cli}/test/000000/depth/000000.png --depth-scale 0 --K 150,150,80,60)
add_test(NAME cli.estimate_rgb_as_depth
         COMMAND ${_fail} "000000.png' has 3 channels; a depth map has one"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --depth ${_img} --K 150,150,80,60)
add_test(NAME cli.estimate_icp_without_depth
         COMMAND ${_fail} "icp refines with the depth map"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --icp --K 150,150,80,60)
# A third stage-1 pass where there is no second, and one too small: refused before any work.
add_test(NAME cli.estimate_third_pass_without_second
         COMMAND ${_fail} "stage1_third_scale 0.250000 needs a second stage-1 pass"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --stage1-second-scale 0 --stage1-third-scale 0.25 --K 150,150,80,60)
add_test(NAME cli.estimate_third_pass_too_small
         COMMAND ${_fail} "stage1_third_scale must be -1 \\(auto\\), 0 \\(none\\) or in \\[0.05, 1\\]"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --stage1-third-scale 0.01 --K 150,150,80,60)
# Growing by a third pass where there is none, or with a fusion other than max: refused alike.
add_test(NAME cli.estimate_third_grows_without_third
         COMMAND ${_fail} "stage1_third_grows_from 80.000000 needs a third stage-1 pass"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --stage1-third-grows-from 80 --K 150,150,80,60)
add_test(NAME cli.estimate_third_grows_needs_max
         COMMAND ${_fail} "stage1_third_grows_from needs stage1_fuse max"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --stage1-third-scale 0.75 --stage1-third-grows-from 80
                 --stage1-fuse mean --K 150,150,80,60)
set_tests_properties(cli.estimate_third_pass_without_second cli.estimate_third_pass_too_small cli.estimate_third_grows_without_third
                     cli.estimate_third_grows_needs_max PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_reframe_out_of_range
         COMMAND ${_fail} "--reframe: Value 5 not in range -1 to 4"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --reframe 5 --K 150,150,80,60)
set_tests_properties(cli.estimate_reframe_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_colour_weight_out_of_range
         COMMAND ${_fail} "--colour-weight: Value 9 not in range"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --colour-weight 9 --K 150,150,80,60)
set_tests_properties(cli.estimate_colour_weight_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_rgb_distance_scale_out_of_range
         COMMAND ${_fail} "--rgb-distance-scale: Value 0.3 not in range"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --rgb-distance-scale 0.3 --K 150,150,80,60)
set_tests_properties(cli.estimate_rgb_distance_scale_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_merge_gap_out_of_range
         COMMAND ${_fail} "merge_gap must be -1 \\(auto\\) or in \\[0, 2\\], not -0.5"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --merge-gap -0.5 --K 150,150,80,60)
set_tests_properties(cli.estimate_merge_gap_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_complete_window_out_of_range
         COMMAND ${_fail} "complete_window must be -1 \\(auto\\) or in \\[0, 2\\], not -0.5"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --complete-by-colour -0.5 --K 150,150,80,60)
set_tests_properties(cli.estimate_complete_window_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_rgb_rank_exponent_out_of_range
         COMMAND ${_fail} "--rgb-rank-exponent: Value 5 not in range"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --rgb-rank-exponent 5 --K 150,150,80,60)
set_tests_properties(cli.estimate_rgb_rank_exponent_out_of_range PROPERTIES FIXTURES_REQUIRED cli_inputs)
add_test(NAME cli.estimate_stage1_grid_unknown
         COMMAND ${_fail} "--stage1-grid: foo not in"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --stage1-grid foo --K 150,150,80,60)
set_tests_properties(cli.estimate_stage1_grid_unknown PROPERTIES FIXTURES_REQUIRED cli_inputs)
# A cell head asked for with weights that hold none: refused before any onboarding.
add_test(NAME cli.estimate_cells_head_absent
         COMMAND ${_fail} "the cell head was asked for, but the weights file .* has none"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --cells-head trained --K 150,150,80,60)
add_test(NAME cli.estimate_vis_over_input
         COMMAND ${_fail} "is the input .* refusing to overwrite it"
                 $<TARGET_FILE:osop_cli> estimate --model ${_model} --rgb ${_img} --vis ${_img} --K 150,150,80,60)
set_tests_properties(cli.estimate_depth_scale_zero cli.estimate_rgb_as_depth cli.estimate_icp_without_depth cli.estimate_vis_over_input
                     cli.estimate_cells_head_absent
                     PROPERTIES FIXTURES_REQUIRED cli_inputs)
# run-bop: a resumed run with other settings, an object without targets and --max-images 0
# were accepted before (mixed CSV rows, an empty CSV, every image).
# A bank that cannot fit is refused from the options (std::bad_alloc before).
add_test(NAME cli.onboard_too_many_templates
         COMMAND ${_fail} "1000000 views x 36 in-plane templates of 64.2 pixels need 1483.8 GB"
                 $<TARGET_FILE:osop_cli> onboard ${_model} --views 1000000 --inplane 36 --out ${_cli}/huge --full-bank)
set_tests_properties(cli.onboard_too_many_templates PROPERTIES FIXTURES_REQUIRED cli_inputs)
# osop onboard builds the estimator's cache (slim bank, stage-1 descriptor, int8 cells).
add_test(NAME cli.onboard_estimator_cache
         COMMAND $<TARGET_FILE:osop_cli> onboard ${PROJECT_SOURCE_DIR}/assets/demo/demo_object.obj --out ${CMAKE_CURRENT_BINARY_DIR}/demo_cache
                 --views 12 --inplane 1 --force)
set_tests_properties(cli.onboard_estimator_cache PROPERTIES
                     PASS_REGULAR_EXPRESSION "onboarded .*demo_object.obj: 12 templates \\(12 views x 1 in-plane\\) into .*demo_cache in [0-9.]+ s .*cache [0-9.]+ MB\n  of which: stage-1 descriptor [0-9.]+ s, rendering [0-9.]+ s [^\n]*pretrained cells [0-9.]+ s")
add_test(NAME cli.onboard_size_without_full_bank
         COMMAND ${_fail} "--size and --distance apply to --full-bank only" $<TARGET_FILE:osop_cli> onboard ${PROJECT_SOURCE_DIR}/assets/demo/demo_object.obj --out ${CMAKE_CURRENT_BINARY_DIR}/demo_cache
                 --size 128)
add_test(NAME cli.runbop_clean COMMAND ${CMAKE_COMMAND} -E rm -rf ${_cli}/rb)  # a rerun starts from no CSV
add_test(NAME cli.runbop_first
         COMMAND $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli} --out ${_cli}/rb/r.csv --views 12 --inplane 1 --query-rotations 1 --max-images 1)
# ... printing a line per image (to stderr, in a log as on a terminal).
set_tests_properties(cli.runbop_first PROPERTIES PASS_REGULAR_EXPRESSION "run-bop 1/1: scene 0 image 0, [0-9]+ objects, [0-9]+ estimates")
set_tests_properties(cli.runbop_clean PROPERTIES FIXTURES_SETUP cli_runbop FIXTURES_REQUIRED cli_inputs)
set_tests_properties(cli.runbop_first PROPERTIES FIXTURES_SETUP cli_runbop FIXTURES_REQUIRED cli_inputs DEPENDS cli.runbop_clean)
# --max-instances 1 keeps one stage-1 component per object, and the detections file carries
# each estimate's stage-1 score, rank and similarity (for studying a score offline); its
# boxes are in bbox_visib's convention (w = x_max - x_min), stage1_* in whole pixels.
# (A full-size image with three instances of the demo object: the 160 x 120 one has none found.)
add_test(NAME cli.runbop_three_instances
         COMMAND $<TARGET_FILE:osop_cli> synth --models ${PROJECT_SOURCE_DIR}/assets/demo --out ${_cli}/three --images 1 --seed 2)
add_test(NAME cli.runbop_one_instance
         COMMAND $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli}/three --out ${_cli}/rb/one.csv --views 42 --inplane 4 --query-rotations 1 --max-instances 1)
set_tests_properties(cli.runbop_three_instances PROPERTIES FIXTURES_SETUP cli_runbop_one PASS_REGULAR_EXPRESSION "with 3 object instances")
add_test(NAME cli.runbop_detection_figures
         COMMAND python3 -c "import json,collections,sys; d=json.load(open(sys.argv[1])); assert d, 'no detections'; \
c=collections.Counter((x['image_id'],x['category_id']) for x in d); assert max(c.values())==1, c; \
assert all(x['stage1_rank']==0 and 0<x['stage1_score']<=1 and -1<=x['similarity']<=1 and x['stage1_pixels']>0 for x in d), d; \
assert all(x['bbox']==[x['stage1_x'],x['stage1_y'],x['stage1_w']-1,x['stage1_h']-1] for x in d), d; print('ok', len(d))"
                 ${_cli}/rb/one.csv.detections.json)
# --detection-box pose: the same estimates, each box the model projected at its pose (inside
# the image, not stage 1's box, which stays in the stage1_* fields).
add_test(NAME cli.runbop_pose_boxes
         COMMAND $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli}/three --out ${_cli}/rb/pose.csv --views 42 --inplane 4 --query-rotations 1 --max-instances 1
                 --detection-box pose)
add_test(NAME cli.runbop_pose_box_figures
         COMMAND python3 -c "import json,sys; a=json.load(open(sys.argv[1])); b=json.load(open(sys.argv[2])); assert len(a)==len(b)>0, (len(a),len(b)); \
assert all(x['stage1_x']==y['stage1_x'] and x['score']==y['score'] for x,y in zip(a,b)), 'other estimates'; \
assert all(w>0 and h>0 and x>=0 and y>=0 and x+w<=640 and y+h<=480 for x,y,w,h in (d['bbox'] for d in b)), b; \
assert any(d['bbox']!=[d['stage1_x'],d['stage1_y'],d['stage1_w']-1,d['stage1_h']-1] for d in b), 'pose boxes are stage 1 boxes'; print('ok', len(b))"
                 ${_cli}/rb/one.csv.detections.json ${_cli}/rb/pose.csv.detections.json)
set_tests_properties(cli.runbop_pose_boxes PROPERTIES FIXTURES_REQUIRED "cli_runbop_one" FIXTURES_SETUP cli_runbop_pose)
set_tests_properties(cli.runbop_pose_box_figures PROPERTIES FIXTURES_REQUIRED "cli_runbop_one;cli_runbop_pose" PASS_REGULAR_EXPRESSION "^ok [0-9]+")
set_tests_properties(cli.runbop_one_instance PROPERTIES FIXTURES_REQUIRED "cli_runbop" FIXTURES_SETUP cli_runbop_one
                     DEPENDS cli.runbop_three_instances)
set_tests_properties(cli.runbop_detection_figures PROPERTIES FIXTURES_REQUIRED "cli_runbop_one" PASS_REGULAR_EXPRESSION "^ok [0-9]+")
add_test(NAME cli.runbop_resume_other_settings
         COMMAND ${_fail} "was made with other settings"
                 $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli} --out ${_cli}/rb/r.csv --views 12 --inplane 1 --query-rotations 1 --hypotheses 2)
# The settings name the detections' box convention: a run begun before it was bbox_visib's
# (its settings without the line) is refused, not resumed into a file of mixed boxes.
add_test(NAME cli.runbop_settings_name_the_box_convention
         COMMAND ${CMAKE_COMMAND} -E cat ${_cli}/rb/r.csv.settings)
set_tests_properties(cli.runbop_settings_name_the_box_convention PROPERTIES FIXTURES_REQUIRED "cli_inputs;cli_runbop"
                     PASS_REGULAR_EXPRESSION "\ndetection_boxes=bbox_visib\n")
add_test(NAME cli.runbop_unknown_object
         COMMAND ${_fail} "object 999 has no target"
                 $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli} --out ${_cli}/rb/other.csv --views 12 --inplane 1 --objects 999)
add_test(NAME cli.runbop_max_images_zero
         COMMAND ${_fail} "max-images"
                 $<TARGET_FILE:osop_cli> run-bop --dataset ${_cli} --out ${_cli}/rb/other.csv --views 12 --inplane 1 --max-images 0)
set_tests_properties(cli.runbop_resume_other_settings cli.runbop_unknown_object cli.runbop_max_images_zero
                     PROPERTIES FIXTURES_REQUIRED "cli_inputs;cli_runbop")
# eval-stages end to end on the one-image synthetic set, without the floor rows.
add_test(NAME cli.eval_stages_no_floors
         COMMAND $<TARGET_FILE:osop_cli> eval-stages --dataset ${_cli}/small_set --cache ${_cli}/es_cache --views 12 --inplane 1 --query-rotations 1 --no-floors
                 --refine-view 2)
# ... with stage 2's view refinement: the estimator's rows run it, the GT-crop rows add a refined one.
set_tests_properties(cli.eval_stages_no_floors PROPERTIES FIXTURES_REQUIRED "cli_inputs;cli_small"
                     PASS_REGULAR_EXPRESSION "the best template refined \\(2 rounds, 13 views each\\)[^\n]*\n[^\n]*floors not run \\(--no-floors\\)"
                     FAIL_REGULAR_EXPRESSION "raw grey pixels")
# ... with stage 2's turned crops: the estimator's rows and the GT-crop rows turn their crops.
add_test(NAME cli.eval_stages_turned_crops
         COMMAND $<TARGET_FILE:osop_cli> eval-stages --dataset ${_cli}/small_set --cache ${_cli}/es_cache_turned --views 12 --inplane 2 --no-floors
                 --query-rotations 3)
set_tests_properties(cli.eval_stages_turned_crops PROPERTIES FIXTURES_REQUIRED "cli_inputs;cli_small"
                     PASS_REGULAR_EXPRESSION "as run: cells untrained, 3 turned crops\\), background left in[^\n]*\n[^\n]*[0-9]+\\.[0-9] / [^\n]*\n[^\n]*floors not run")
add_test(NAME cli.estimate_depth_setup COMMAND $<TARGET_FILE:osop_cli> synth --models ${PROJECT_SOURCE_DIR}/assets/demo --out ${_cli}/small_set --images 1 --width 80 --height 60)
add_test(NAME cli.estimate_depth_copy COMMAND ${CMAKE_COMMAND} -E copy ${_cli}/small_set/test/000000/rgb/000000.png ${_cli}/small.png)
set_tests_properties(cli.estimate_depth_setup PROPERTIES FIXTURES_SETUP cli_small FIXTURES_REQUIRED cli_inputs)
set_tests_properties(cli.estimate_depth_copy PROPERTIES FIXTURES_SETUP cli_small FIXTURES_REQUIRED cli_inputs DEPENDS cli.estimate_depth_setup)
set_tests_properties(cli.estimate_missing_model cli.estimate_unreadable_image cli.estimate_K_does_not_fit
                     PROPERTIES FIXTURES_REQUIRED cli_inputs)
set_tests_properties(cli.estimate_depth_of_another_size PROPERTIES FIXTURES_REQUIRED "cli_inputs;cli_small")

# The classical peers' adapters (tools/peers), when libopencv-contrib-dev is present.
if(TARGET osop_peers)
  add_executable(test_peers test_peers.cpp)
  target_link_libraries(test_peers PRIVATE osop_test_support osop_peers GTest::gtest_main)
  target_compile_definitions(test_peers PRIVATE OSOP_ASSETS="${PROJECT_SOURCE_DIR}/assets")
  gtest_discover_tests(test_peers PROPERTIES ENVIRONMENT "${OSOP_TEST_ENV}" DISCOVERY_TIMEOUT 60)
endif()

# libFuzzer harnesses, in the sanitizer build (scripts/sanitize.sh).
if(OSOP_FUZZ)
  add_subdirectory(fuzz)
endif()

# The sanitizer pass (label slow, about N minutes on 2 cores): scripts/sanitize.sh builds
# osop with clang, ASan and UBSan into build/sanitize and runs this suite and every fuzzer
# there. Skipped, saying why, without clang and its runtimes. `ctest -LE slow` leaves it out.
if(NOT OSOP_SANITIZE AND NOT OSOP_FUZZ)
  add_test(NAME sanitize COMMAND ${PROJECT_SOURCE_DIR}/scripts/sanitize.sh ${CMAKE_BINARY_DIR}/sanitize)
  set_tests_properties(sanitize PROPERTIES LABELS slow RUN_SERIAL TRUE TIMEOUT 3600 SKIP_RETURN_CODE 77)
endif()

# The installable package: cmake --install into a temporary prefix, tools/examples built
# against it with find_package(osop) and run (tests/install_test.sh).
if(NOT OSOP_SANITIZE AND NOT OSOP_FUZZ)
  add_test(NAME install COMMAND ${PROJECT_SOURCE_DIR}/tests/install_test.sh ${CMAKE_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${OSOP_SHARED_DATA})
  set_tests_properties(install PROPERTIES LABELS package TIMEOUT 600)
endif()

# The Python module's pytest suite (tests/python), under the validation layer.
if(OSOP_BUILD_PYTHON)
  execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy, pytest" RESULT_VARIABLE _py_test_deps OUTPUT_QUIET ERROR_QUIET)
  if(_py_test_deps EQUAL 0)
    add_test(NAME python
             COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_BINARY_DIR}/python OSOP_CLI=$<TARGET_FILE:osop_cli>
                     OSOP_SHARED_DATA=${OSOP_SHARED_DATA} OSOP_VALIDATION=1
                     ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python)
    set_tests_properties(python PROPERTIES LABELS python TIMEOUT 600)
  else()
    message(WARNING "python: ${Python_EXECUTABLE} lacks numpy or pytest (Debian: python3-numpy python3-pytest); the Python tests are not registered")
  endif()
endif()

# Every test registered with add_test above runs with the built-in GEMM tiles too (the
# discovered gtest suites get OSOP_TUNE=0 through their ENVIRONMENT).
get_property(_direct_tests DIRECTORY PROPERTY TESTS)
foreach(t IN LISTS _direct_tests)
  set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT "OSOP_TUNE=0")
endforeach()
