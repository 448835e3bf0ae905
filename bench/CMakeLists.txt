# gridloc_bench: Google Benchmark executable, one benchmark per kernel stage and backend, named
# BM_<Stage>/<impl>/<size> with items_per_second (DESIGN.md "Command-line contract").
# Inputs come from tests/support, shared with the test suite.
find_package(benchmark REQUIRED)

add_executable(gridloc_bench gridloc_bench.cpp)
# FFTW (found by the library's CMakeLists) for the textbook FFTW phase correlation peer; OpenMP
# to run the OpenCV peer's batch on every core.
target_link_libraries(gridloc_bench PRIVATE gridloc_test_support benchmark::benchmark PkgConfig::FFTW3F
                      OpenMP::OpenMP_CXX)
target_compile_options(gridloc_bench PRIVATE ${GRIDLOC_WARNINGS})

# The peer library of Guo's implementation (Debian libmrpt-dev, installed by scripts/setup.sh):
# its likelihood-field scoring and 2D ICP run beside ours. Optional for users building by hand.
find_package(mrpt-maps QUIET)
find_package(mrpt-slam QUIET)
if(mrpt-maps_FOUND AND mrpt-slam_FOUND)
  target_link_libraries(gridloc_bench PRIVATE mrpt::maps mrpt::slam)
  target_compile_definitions(gridloc_bench PRIVATE GRIDLOC_HAVE_MRPT)
  message(STATUS "gridloc_bench: MRPT ${mrpt-maps_VERSION} peers enabled")
else()
  message(STATUS "gridloc_bench: MRPT not found (libmrpt-dev), its peer benchmarks are left out")
endif()
