// Backend selection: explicit choices, environment variables, auto fallback with a reason.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>

#include "host/backend.hpp"
#include "host/kernel_sources.hpp"
#include "tests/support/inputs.hpp"

namespace gridloc {
namespace {

class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    const char* old = std::getenv(name);
    had_ = old != nullptr;
    if (had_) old_ = old;
    if (value)
      setenv(name, value, 1);
    else
      unsetenv(name);
  }
  ~ScopedEnv() {
    if (had_)
      setenv(name_, old_.c_str(), 1);
    else
      unsetenv(name_);
  }

 private:
  const char* name_;
  bool had_ = false;
  std::string old_;
};

bool HaveOpenCl() {
  const auto kinds = testing::BackendKinds();
  return std::find(kinds.begin(), kinds.end(), "opencl") != kinds.end();
}

TEST(Engine, ParsesBackendNames) {
  EXPECT_EQ(ParseBackendChoice("auto"), BackendChoice::kAuto);
  EXPECT_EQ(ParseBackendChoice("opencl"), BackendChoice::kOpenCl);
  EXPECT_EQ(ParseBackendChoice("cpu"), BackendChoice::kCpu);
  EXPECT_THROW(ParseBackendChoice("cuda"), Error);
  EXPECT_THROW(Engine(EngineOptions{"gpu", "", ""}), Error);
}

TEST(Engine, CpuOnRequestAndFromTheEnvironment) {
  EXPECT_EQ(Engine(EngineOptions{"cpu", "", ""}).backend_kind(), "cpu");
  ScopedEnv env("GRIDLOC_BACKEND", "cpu");
  const Engine e;
  EXPECT_EQ(e.backend_kind(), "cpu");
  EXPECT_TRUE(e.fallback_reason().empty());
}

TEST(Engine, ExplicitOpenClWithAnUnknownDeviceIsAnError) {
  try {
    Engine e(EngineOptions{"opencl", "no-such-device-xyz", ""});
    FAIL() << "accepted an unknown device";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnavailable);
  }
  try {
    Engine e(EngineOptions{"opencl", "9:9", ""});
    FAIL() << "accepted device 9:9";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kUnavailable);
  }
}

TEST(Engine, AWorkGroupSizeThatIsNotAPositiveNumberIsAnError) {
  if (!HaveOpenCl()) GTEST_SKIP() << "no OpenCL device";
  for (const char* bad : {"many", "0", "-32", "64x", ""}) {
    ScopedEnv env("GRIDLOC_WORK_GROUP", bad);
    try {
      Engine e(EngineOptions{"opencl", "", ""});
      FAIL() << "accepted GRIDLOC_WORK_GROUP='" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("GRIDLOC_WORK_GROUP"), std::string::npos) << e.what();
    }
    // auto falls back to the CPU and says why.
    const Engine fallback(EngineOptions{"auto", "", ""});
    EXPECT_EQ(fallback.backend_kind(), "cpu");
    EXPECT_NE(fallback.fallback_reason().find("GRIDLOC_WORK_GROUP"), std::string::npos)
        << fallback.fallback_reason();
  }
  ScopedEnv env("GRIDLOC_WORK_GROUP", "48");
  EXPECT_EQ(Engine(EngineOptions{"opencl", "", ""}).backend_kind(), "opencl");
}

TEST(Engine, AutoFallsBackToCpuAndSaysWhy) {
  ScopedEnv env("GRIDLOC_DEVICE", "no-such-device-xyz");
  const Engine e(EngineOptions{"auto", "", ""});
  EXPECT_EQ(e.backend_kind(), "cpu");
  EXPECT_FALSE(e.fallback_reason().empty());
}

TEST(Engine, AutoPicksOpenClWhenADeviceWorks) {
  if (!HaveOpenCl()) GTEST_SKIP() << "no OpenCL device";
  ScopedEnv env("GRIDLOC_BACKEND", nullptr);
  ScopedEnv dev("GRIDLOC_DEVICE", nullptr);
  const Engine e;
  EXPECT_EQ(e.backend_kind(), "opencl") << e.fallback_reason();
  // The device listing marks exactly the device auto uses.
  int marked = 0;
  for (const auto& d : ListDevices()) marked += d.auto_pick;
  EXPECT_EQ(marked, 1);
  // Selection by index and by name substring.
  EXPECT_EQ(Engine(EngineOptions{"opencl", "0:0", ""}).backend_kind(), "opencl");
  const std::string name = ListDevices().front().platform;
  EXPECT_EQ(Engine(EngineOptions{"opencl", name.substr(0, 5), ""}).backend_kind(), "opencl");
}

TEST(Engine, RoutesStagesOffACpuDeviceOnlyWhenAskedToRouteAutomatically) {
  EXPECT_THROW(Engine(EngineOptions{"cpu", "", "gpu"}), Error);
  EXPECT_EQ(ParseRouting(""), Routing::kAuto);
  EXPECT_EQ(ParseRouting("device"), Routing::kDevice);
  const Stage stages[] = {Stage::kWeighting, Stage::kRasterization, Stage::kScoring,
                          Stage::kCandidateSearch, Stage::kSpectral};
  const Engine cpu(EngineOptions{"cpu", "", "auto"});
  for (Stage s : stages) EXPECT_EQ(cpu.stage_backend_kind(s), "cpu") << StageName(s);
  if (!HaveOpenCl()) GTEST_SKIP() << "no OpenCL device";
  const Engine device(EngineOptions{"opencl", "", "device"});
  const Engine automatic(EngineOptions{"opencl", "", "auto"});
  const bool cpu_device = device.backend().device_type() == "CPU";
  for (Stage s : stages) {
    EXPECT_EQ(device.stage_backend_kind(s), "opencl") << StageName(s);
    EXPECT_EQ(automatic.stage_backend_kind(s), cpu_device ? "cpu" : "opencl") << StageName(s);
  }
  // The chosen backend stays the device either way (parity tests use it directly).
  EXPECT_EQ(automatic.backend_kind(), "opencl");
  EXPECT_NE(automatic.routing_summary().find(cpu_device ? "CPU fallback" : "every stage on"),
            std::string::npos)
      << automatic.routing_summary();
}

TEST(OpenClPrograms, AreCachedPerDeviceAcrossEngines) {
  if (!HaveOpenCl()) GTEST_SKIP() << "no OpenCL device";
  { Engine first(EngineOptions{"opencl", "", ""}); }
  const int64_t builds = internal::OpenClProgramBuilds();
  Engine second(EngineOptions{"opencl", "", ""});
  Engine third(EngineOptions{"opencl", "0:0", ""});
  EXPECT_EQ(internal::OpenClProgramBuilds(), builds)
      << "a second engine on the device rebuilt its programs";
  internal::BuildOpenClSource("", "__kernel void gl_cache_probe(__global int* a) { a[0] = 1; }");
  EXPECT_EQ(internal::OpenClProgramBuilds(), builds + 1);
  internal::BuildOpenClSource("", "__kernel void gl_cache_probe(__global int* a) { a[0] = 1; }");
  EXPECT_EQ(internal::OpenClProgramBuilds(), builds + 1)
      << "the same source and options were built twice";
}

TEST(OpenClPrograms, BuildErrorsCarryTheStatusAndTheLog) {
  if (!HaveOpenCl()) GTEST_SKIP() << "no OpenCL device";
  try {
    internal::BuildOpenClSource(
        "", "__kernel void broken(__global int* a) { a[0] = undeclared_name; }");
    FAIL() << "a broken program built";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kOpenCl);
    EXPECT_EQ(e.opencl_status(), -11);  // CL_BUILD_PROGRAM_FAILURE
    EXPECT_NE(e.build_log().find("undeclared_name"), std::string::npos) << e.build_log();
    EXPECT_NE(std::string(e.what()).find("CL_BUILD_PROGRAM_FAILURE"), std::string::npos)
        << e.what();
  }
}

TEST(EmbeddedKernels, EveryKernelFileIsEmbeddedWithItsIncludesInlined) {
  const auto& sources = ocl::EmbeddedKernelSources();
  for (const char* want : {"weight_points", "rasterize"}) {
    const auto it = std::find_if(sources.begin(), sources.end(), [&](const ocl::KernelSource& s) {
      return std::string(s.name) == want;
    });
    ASSERT_NE(it, sources.end()) << want;
    const std::string text = it->source;
    EXPECT_EQ(text.find("#include \""), std::string::npos)
        << want << ": an include was not inlined";
    EXPECT_NE(text.find("gl_"), std::string::npos) << want << ": the common helpers are missing";
    EXPECT_NE(text.find("__kernel"), std::string::npos) << want;
    EXPECT_EQ(std::string(it->sha256).size(), 64u) << want;
  }
}

}  // namespace
}  // namespace gridloc
