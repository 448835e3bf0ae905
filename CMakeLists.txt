# gridloc: grid-map vehicle localization engine (Guo et al. 2016, Rohde et al. 2016).
cmake_minimum_required(VERSION 3.25)
project(gridloc VERSION 0.1.0 LANGUAGES CXX)

option(GRIDLOC_WITH_OPENCL "Build the OpenCL backend (falls back to CPU-only when OpenCL is absent)" ON)
option(GRIDLOC_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GRIDLOC_BUILD_BENCH "Build the Google Benchmark executable gridloc_bench" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(OpenMP REQUIRED)
find_package(ZLIB REQUIRED)
find_package(BZip2 REQUIRED)
find_package(Threads REQUIRED)
# FFTW (Debian libfftw3-dev): the CPU twins' FFTs.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)

set(GRIDLOC_HAVE_OPENCL OFF)
if(GRIDLOC_WITH_OPENCL)
  find_package(OpenCL 1.2)
  find_path(GRIDLOC_CLHPP_DIR CL/opencl.hpp)
  if(OpenCL_FOUND AND GRIDLOC_CLHPP_DIR)
    set(GRIDLOC_HAVE_OPENCL ON)
    message(STATUS "gridloc: OpenCL backend enabled (${OpenCL_LIBRARIES})")
  else()
    message(WARNING "gridloc: OpenCL headers/loader not found: building CPU-only "
                    "(install ocl-icd-opencl-dev opencl-headers opencl-clhpp-headers pocl-opencl-icd)")
  endif()
else()
  message(STATUS "gridloc: GRIDLOC_WITH_OPENCL=OFF: building CPU-only")
endif()

# Kernels are embedded at build time: one generated source with name, text (includes inlined)
# and SHA-256 per .cl file, so nothing depends on the working directory at run time.
file(GLOB GRIDLOC_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cl)
file(GLOB GRIDLOC_KERNEL_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/common/*.h)
set(GRIDLOC_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/generated/kernels_embedded.cpp)
add_custom_command(
  OUTPUT ${GRIDLOC_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DKERNEL_DIR=${CMAKE_CURRENT_SOURCE_DIR}/kernels -DOUTPUT=${GRIDLOC_EMBEDDED}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kernels.cmake
  DEPENDS ${GRIDLOC_KERNEL_SOURCES} ${GRIDLOC_KERNEL_HEADERS} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels")

set(GRIDLOC_WARNINGS -Wall -Wextra -Wpedantic -Wno-ignored-attributes)
# The CPU twins must round exactly like the kernels (built with FP_CONTRACT OFF): no fused multiply-add.
set(GRIDLOC_FP_FLAGS -ffp-contract=off)

# Every source of host/ (and its sub-folders) and fallback-cpu/ belongs to the library.
file(GLOB_RECURSE GRIDLOC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/host/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/fallback-cpu/*.cpp)
add_library(gridloc ${GRIDLOC_SOURCES} ${GRIDLOC_EMBEDDED})
add_library(gridloc::gridloc ALIAS gridloc)
target_include_directories(gridloc
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/kernels)
target_link_libraries(gridloc PUBLIC Eigen3::Eigen PRIVATE ${OpenCV_LIBS} OpenMP::OpenMP_CXX ZLIB::ZLIB BZip2::BZip2
                                      Threads::Threads PkgConfig::FFTW3F)
target_compile_options(gridloc PRIVATE ${GRIDLOC_WARNINGS} ${GRIDLOC_FP_FLAGS})
# The CPU twins for the build machine's instruction set, as PoCL compiles the kernels for it
# (gathers and bilinear sampling vectorize, floor is one instruction): the FMT registration's
# twins take 88 ms instead of 121 on the 2-core VM. Off for binaries that must run on other CPUs.
# -fno-math-errno -fno-trapping-math: sqrt and floor are single instructions (no errno guard, no
# care for floating-point exception flags), so the twins' loops vectorize; the values are the same.
option(GRIDLOC_NATIVE "Compile the CPU twins with -march=native" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-march=native GRIDLOC_HAVE_MARCH_NATIVE)
# The likelihood field's passes (host/likelihood.cpp) take the same flags: built for every submap
# the tracker enters, beside the frames' matching; so do the spectral host passes over whole
# images (host/spectral*.cpp: every correlation's windowed energies and shrunk images).
file(GLOB GRIDLOC_TWIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fallback-cpu/*.cpp)
list(APPEND GRIDLOC_TWIN_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/host/likelihood.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/host/spectral.cpp ${CMAKE_CURRENT_SOURCE_DIR}/host/spectral_prep.cpp)
set(GRIDLOC_TWIN_FLAGS -fno-math-errno -fno-trapping-math)
if(GRIDLOC_NATIVE AND GRIDLOC_HAVE_MARCH_NATIVE)
  list(APPEND GRIDLOC_TWIN_FLAGS -march=native)
endif()
set_source_files_properties(${GRIDLOC_TWIN_SOURCES} PROPERTIES COMPILE_OPTIONS "${GRIDLOC_TWIN_FLAGS}")
# The scoring twin without AVX-512 (its 8 x 64-bit sums otherwise take 512-bit registers): on the
# Skylake-SP VM, ml's scoring kernel took 0.65-0.75 of the time and the weighting after it less
# too (frames 0:3000, three alternated pairs; bench/RESULTS.md). Harmless where there is none.
check_cxx_compiler_flag(-mno-avx512f GRIDLOC_HAVE_NO_AVX512F)
if(GRIDLOC_HAVE_NO_AVX512F)
  set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/fallback-cpu/score_candidates.cpp APPEND
               PROPERTY COMPILE_OPTIONS -mno-avx512f)
endif()
if(GRIDLOC_HAVE_OPENCL)
  target_compile_definitions(gridloc PRIVATE GRIDLOC_HAVE_OPENCL=1 CL_HPP_TARGET_OPENCL_VERSION=120
                                             CL_HPP_MINIMUM_OPENCL_VERSION=120 CL_HPP_ENABLE_EXCEPTIONS=1)
  target_include_directories(gridloc PRIVATE ${OpenCL_INCLUDE_DIRS} ${GRIDLOC_CLHPP_DIR})
  target_link_libraries(gridloc PRIVATE OpenCL::OpenCL)
endif()
# VkFFT (header-only, Debian libvkfft-dev) does the device's 2D FFTs when present; without it (or
# with GRIDLOC_FFT=stockham at run time) the spectral stages use gridloc's own Stockham kernels.
if(GRIDLOC_HAVE_OPENCL)
  find_path(GRIDLOC_VKFFT_DIR vkFFT.h)
  if(GRIDLOC_VKFFT_DIR)
    message(STATUS "gridloc: VkFFT found (${GRIDLOC_VKFFT_DIR}/vkFFT.h): the device FFT")
    target_compile_definitions(gridloc PRIVATE GRIDLOC_HAVE_VKFFT=1)
    target_include_directories(gridloc SYSTEM PRIVATE ${GRIDLOC_VKFFT_DIR})
  else()
    message(STATUS "gridloc: VkFFT not found (libvkfft-dev): the device FFT is gridloc's own")
  endif()
endif()

# The CLI: apps/gridloc_main.cpp dispatches to the sub-commands of apps/*.cpp.
file(GLOB GRIDLOC_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/apps/*.cpp)
add_executable(gridloc_cli ${GRIDLOC_APP_SOURCES})
set_target_properties(gridloc_cli PROPERTIES OUTPUT_NAME gridloc)
target_link_libraries(gridloc_cli PRIVATE gridloc::gridloc)
target_compile_options(gridloc_cli PRIVATE ${GRIDLOC_WARNINGS})

set(GRIDLOC_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../shared/data CACHE PATH "Real recordings (never copied into the repo)")

if(GRIDLOC_BUILD_TESTS OR GRIDLOC_BUILD_BENCH)
  add_subdirectory(tests/support)
endif()
if(GRIDLOC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRIDLOC_BUILD_BENCH)
  add_subdirectory(bench)
endif()
