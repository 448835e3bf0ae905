# GoogleTest suite: unit/, parity/ (every kernel against its CPU twin, label `parity`),
# integration/ (whole runs on real data). One PoCL kernel cache for the whole run.
find_package(GTest REQUIRED)
include(GoogleTest)

set(GRIDLOC_TEST_ENV "POCL_CACHE_DIR=${CMAKE_BINARY_DIR}/pocl-cache")

function(gridloc_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gridloc_test_support GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${GRIDLOC_WARNINGS} ${GRIDLOC_FP_FLAGS})
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} ENVIRONMENT "${GRIDLOC_TEST_ENV}"
                       DISCOVERY_TIMEOUT 120)
endfunction()

gridloc_test(gridloc_unit_tests unit
  unit/test_grid.cpp
  unit/test_kitti.cpp
  unit/test_engine.cpp
  unit/test_weighting.cpp
  unit/test_rasterize.cpp)
gridloc_test(gridloc_parity_tests parity parity/test_parity.cpp)
gridloc_test(gridloc_integration_tests integration integration/test_kitti_grid.cpp)
