# gridloc_bench: Google Benchmark executable, one benchmark per kernel stage and backend, named
# BM_<Stage>/<impl>/<size> with items_per_second (DESIGN.md "Command-line contract").
# Inputs come from tests/support (shared with the test suite); its source is compiled in here
# directly because the gridloc_test_support target only exists with GRIDLOC_BUILD_TESTS=ON.
find_package(benchmark REQUIRED)

add_executable(gridloc_bench
  gridloc_bench.cpp
  ${PROJECT_SOURCE_DIR}/tests/support/inputs.cpp)
target_include_directories(gridloc_bench PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/kernels)
target_compile_definitions(gridloc_bench PRIVATE GRIDLOC_TEST_DATA_DIR="${GRIDLOC_DATA_DIR}")
target_link_libraries(gridloc_bench PRIVATE gridloc::gridloc benchmark::benchmark)
target_compile_options(gridloc_bench PRIVATE ${GRIDLOC_WARNINGS})
