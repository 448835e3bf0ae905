# Shared inputs of the tests and the benchmarks (one descriptor for both).
add_library(gridloc_test_support STATIC inputs.cpp sim_run.cpp)
target_include_directories(gridloc_test_support PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/kernels)
find_package(GTest REQUIRED)
target_link_libraries(gridloc_test_support PUBLIC gridloc::gridloc ${OpenCV_LIBS} GTest::gtest)
target_compile_definitions(gridloc_test_support PRIVATE GRIDLOC_TEST_DATA_DIR="${GRIDLOC_DATA_DIR}")
target_compile_options(gridloc_test_support PRIVATE ${GRIDLOC_WARNINGS})
