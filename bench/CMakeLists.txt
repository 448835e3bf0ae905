# gridloc_bench: Google Benchmark executable, one benchmark per kernel stage and backend, named
# BM_<Stage>/<impl>/<size> with items_per_second (DESIGN.md "Command-line contract").
# Inputs come from tests/support, shared with the test suite.
find_package(benchmark REQUIRED)

add_executable(gridloc_bench gridloc_bench.cpp)
target_link_libraries(gridloc_bench PRIVATE gridloc_test_support benchmark::benchmark)
target_compile_options(gridloc_bench PRIVATE ${GRIDLOC_WARNINGS})
