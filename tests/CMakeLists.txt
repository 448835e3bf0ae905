# GoogleTest suite: unit/, parity/ (every kernel against its CPU twin, label `parity`),
# integration/ (whole runs on real data). One PoCL kernel cache for the whole run.
find_package(GTest REQUIRED)
include(GoogleTest)

set(GRIDLOC_TEST_ENV "POCL_CACHE_DIR=${CMAKE_BINARY_DIR}/pocl-cache;GRIDLOC_FFTW_WISDOM=${CMAKE_BINARY_DIR}/fftw-wisdom")

function(gridloc_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE gridloc_test_support GTest::gtest_main ZLIB::ZLIB BZip2::BZip2)
  target_compile_options(${name} PRIVATE ${GRIDLOC_WARNINGS} ${GRIDLOC_FP_FLAGS})
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} ENVIRONMENT "${GRIDLOC_TEST_ENV}"
                       DISCOVERY_TIMEOUT 120)
endfunction()

file(GLOB GRIDLOC_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*.cpp)
file(GLOB GRIDLOC_PARITY_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/parity/*.cpp)
file(GLOB GRIDLOC_INTEGRATION_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/integration/*.cpp)
gridloc_test(gridloc_unit_tests unit ${GRIDLOC_UNIT_TESTS})
gridloc_test(gridloc_parity_tests parity ${GRIDLOC_PARITY_TESTS})
gridloc_test(gridloc_integration_tests integration ${GRIDLOC_INTEGRATION_TESTS})

# The parity suite once more with explicit work-groups of 48 work-items on every 1D launch
# (GRIDLOC_WORK_GROUP; GPUs get theirs from device queries, PoCL otherwise sizes its own): every
# kernel's range guard under a group size that divides none of the ranges, and the tiled scoring
# kernel with that group.
add_test(NAME Parity.EveryKernelUnderExplicitWorkGroupsOf48 COMMAND gridloc_parity_tests)
set_tests_properties(Parity.EveryKernelUnderExplicitWorkGroupsOf48 PROPERTIES LABELS parity
                     ENVIRONMENT "${GRIDLOC_TEST_ENV};GRIDLOC_WORK_GROUP=48")

# The FFTW planner's rigor from GRIDLOC_FFTW_RIGOR: `patient` (into a wisdom file of its own, so
# that the shared one keeps what the default finds) and a value it refuses.
add_test(NAME SpectralTwin.FftwRigorPatient COMMAND gridloc_unit_tests
         --gtest_filter=SpectralTwin.FftwRigorComesFromTheEnvironment)
set_tests_properties(SpectralTwin.FftwRigorPatient PROPERTIES LABELS unit ENVIRONMENT
  "${GRIDLOC_TEST_ENV};GRIDLOC_FFTW_WISDOM=${CMAKE_BINARY_DIR}/fftw-wisdom-patient;GRIDLOC_FFTW_RIGOR=patient")
add_test(NAME SpectralTwin.FftwRigorUnknown COMMAND gridloc_unit_tests
         --gtest_filter=SpectralTwin.FftwRigorComesFromTheEnvironment)
set_tests_properties(SpectralTwin.FftwRigorUnknown PROPERTIES LABELS unit
                     ENVIRONMENT "${GRIDLOC_TEST_ENV};GRIDLOC_FFTW_RIGOR=bogus")

# The command line's frame log (tests/cli/frame_log.sh) on the tiny simulated run.
add_test(NAME Cli.LocalizeFrameLogCarriesTheMapMatch
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/frame_log.sh $<TARGET_FILE:gridloc_cli>)
set_tests_properties(Cli.LocalizeFrameLogCarriesTheMapMatch PROPERTIES LABELS integration
                     ENVIRONMENT "${GRIDLOC_TEST_ENV}")
