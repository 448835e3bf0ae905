// The OpenCL backend: platform/device selection, the per-device context with its program cache
// (keyed by device, source hash and build options), grow-only buffer pools, and one method per
// kernel stage. The only file that depends on GRIDLOC_HAVE_OPENCL.
#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstdlib>
#include <map>
#include <mutex>
#include <tuple>

#include "gridloc/engine.hpp"
#include "gridloc/error.hpp"
#include "host/backend.hpp"
#include "host/kernel_sources.hpp"
#include "host/spectral_prep.hpp"

#ifdef GRIDLOC_HAVE_OPENCL
#include <CL/opencl.hpp>
#ifdef GRIDLOC_HAVE_VKFFT
#define VKFFT_BACKEND 3  // OpenCL
#include <vkFFT.h>
#endif
#endif

namespace gridloc {

#ifndef GRIDLOC_HAVE_OPENCL

bool BuiltWithOpenCl() { return false; }
std::vector<DeviceInfo> ListDevices(std::string* error) {
  if (error)
    *error = "gridloc was built without OpenCL (GRIDLOC_WITH_OPENCL=OFF or no OpenCL found)";
  return {};
}
namespace internal {
std::unique_ptr<Backend> MakeOpenClBackend(const std::string&) {
  throw Error(ErrorCode::kUnavailable, "gridloc was built without OpenCL");
}
void BuildOpenClSource(const std::string&, const std::string&) {
  throw Error(ErrorCode::kUnavailable, "gridloc was built without OpenCL");
}
int64_t OpenClProgramBuilds() { return 0; }
OpenClBufferCounters OpenClBuffers() { return {}; }
}  // namespace internal

#else  // GRIDLOC_HAVE_OPENCL

namespace {

const char* StatusName(int status) {
  switch (status) {
    case CL_SUCCESS:
      return "CL_SUCCESS";
    case CL_DEVICE_NOT_FOUND:
      return "CL_DEVICE_NOT_FOUND";
    case CL_DEVICE_NOT_AVAILABLE:
      return "CL_DEVICE_NOT_AVAILABLE";
    case CL_COMPILER_NOT_AVAILABLE:
      return "CL_COMPILER_NOT_AVAILABLE";
    case CL_MEM_OBJECT_ALLOCATION_FAILURE:
      return "CL_MEM_OBJECT_ALLOCATION_FAILURE";
    case CL_OUT_OF_RESOURCES:
      return "CL_OUT_OF_RESOURCES";
    case CL_OUT_OF_HOST_MEMORY:
      return "CL_OUT_OF_HOST_MEMORY";
    case CL_BUILD_PROGRAM_FAILURE:
      return "CL_BUILD_PROGRAM_FAILURE";
    case CL_INVALID_VALUE:
      return "CL_INVALID_VALUE";
    case CL_INVALID_DEVICE:
      return "CL_INVALID_DEVICE";
    case CL_INVALID_CONTEXT:
      return "CL_INVALID_CONTEXT";
    case CL_INVALID_MEM_OBJECT:
      return "CL_INVALID_MEM_OBJECT";
    case CL_INVALID_BUILD_OPTIONS:
      return "CL_INVALID_BUILD_OPTIONS";
    case CL_INVALID_PROGRAM_EXECUTABLE:
      return "CL_INVALID_PROGRAM_EXECUTABLE";
    case CL_INVALID_KERNEL_NAME:
      return "CL_INVALID_KERNEL_NAME";
    case CL_INVALID_KERNEL_ARGS:
      return "CL_INVALID_KERNEL_ARGS";
    case CL_INVALID_ARG_INDEX:
      return "CL_INVALID_ARG_INDEX";
    case CL_INVALID_ARG_SIZE:
      return "CL_INVALID_ARG_SIZE";
    case CL_INVALID_WORK_GROUP_SIZE:
      return "CL_INVALID_WORK_GROUP_SIZE";
    case CL_INVALID_GLOBAL_WORK_SIZE:
      return "CL_INVALID_GLOBAL_WORK_SIZE";
    case CL_INVALID_BUFFER_SIZE:
      return "CL_INVALID_BUFFER_SIZE";
    case CL_PLATFORM_NOT_FOUND_KHR:
      return "CL_PLATFORM_NOT_FOUND_KHR";
    default:
      return "CL_UNKNOWN_STATUS";
  }
}

Error ToError(const cl::Error& e, const std::string& context) {
  return Error(ErrorCode::kOpenCl,
               context + ": " + e.what() + " returned " + StatusName(e.err()) + " (" +
                   std::to_string(e.err()) + ")",
               e.err());
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\0' || std::isspace(static_cast<unsigned char>(s.back()))))
    s.pop_back();
  return s;
}

std::string TypeName(cl_device_type t) {
  if (t & CL_DEVICE_TYPE_GPU) return "GPU";
  if (t & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
  if (t & CL_DEVICE_TYPE_CPU) return "CPU";
  return "other";
}

struct FoundDevice {
  DeviceInfo info;
  cl::Device device;
};

// Every device of every platform, with whether it has what the kernels need.
std::vector<FoundDevice> Enumerate() {
  std::vector<FoundDevice> out;
  std::vector<cl::Platform> platforms;
  cl::Platform::get(&platforms);  // throws with CL_PLATFORM_NOT_FOUND_KHR when there is none
  for (size_t pi = 0; pi < platforms.size(); ++pi) {
    std::vector<cl::Device> devices;
    try {
      platforms[pi].getDevices(CL_DEVICE_TYPE_ALL, &devices);
    } catch (const cl::Error&) {
      continue;  // a platform without devices
    }
    for (size_t di = 0; di < devices.size(); ++di) {
      FoundDevice f;
      f.device = devices[di];
      f.info.platform_index = static_cast<int>(pi);
      f.info.device_index = static_cast<int>(di);
      f.info.platform = Trimmed(platforms[pi].getInfo<CL_PLATFORM_NAME>());
      f.info.name = Trimmed(devices[di].getInfo<CL_DEVICE_NAME>());
      f.info.type = TypeName(devices[di].getInfo<CL_DEVICE_TYPE>());
      f.info.version = Trimmed(devices[di].getInfo<CL_DEVICE_VERSION>());
      const std::string ext = devices[di].getInfo<CL_DEVICE_EXTENSIONS>();
      std::string missing;
      for (const char* need : {"cl_khr_int64_base_atomics", "cl_khr_int64_extended_atomics"})
        if (ext.find(need) == std::string::npos)
          missing += std::string(missing.empty() ? "" : ", ") + need;
      f.info.usable = missing.empty() && devices[di].getInfo<CL_DEVICE_AVAILABLE>();
      if (!missing.empty())
        f.info.why_not = "lacks " + missing;
      else if (!f.info.usable)
        f.info.why_not = "not available";
      out.push_back(f);
    }
  }
  return out;
}

// The device `auto` picks: the first usable GPU, else the first usable device.
int AutoPick(const std::vector<FoundDevice>& found) {
  for (size_t i = 0; i < found.size(); ++i)
    if (found[i].info.usable && found[i].info.type == "GPU") return static_cast<int>(i);
  for (size_t i = 0; i < found.size(); ++i)
    if (found[i].info.usable) return static_cast<int>(i);
  return -1;
}

// GRIDLOC_DEVICE: "" (auto), "P:D" indices, or a substring of "platform / device".
int Select(const std::vector<FoundDevice>& found, const std::string& spec) {
  if (found.empty()) throw Error(ErrorCode::kUnavailable, "no OpenCL device found");
  if (spec.empty()) {
    const int i = AutoPick(found);
    if (i < 0)
      throw Error(ErrorCode::kUnavailable, "no usable OpenCL device (" + found[0].info.name + ": " +
                                               found[0].info.why_not + ")");
    return i;
  }
  int p = -1, d = -1;
  char tail = 0;
  if (std::sscanf(spec.c_str(), "%d:%d%c", &p, &d, &tail) == 2) {
    for (size_t i = 0; i < found.size(); ++i)
      if (found[i].info.platform_index == p && found[i].info.device_index == d) {
        if (!found[i].info.usable)
          throw Error(ErrorCode::kUnavailable,
                      "OpenCL device " + spec + " " + found[i].info.why_not);
        return static_cast<int>(i);
      }
    throw Error(ErrorCode::kUnavailable, "no OpenCL device " + spec + " (see `gridloc devices`)");
  }
  const std::string needle = Lower(spec);
  for (size_t i = 0; i < found.size(); ++i)
    if (found[i].info.usable &&
        Lower(found[i].info.platform + " / " + found[i].info.name).find(needle) !=
            std::string::npos)
      return static_cast<int>(i);
  throw Error(ErrorCode::kUnavailable,
              "no usable OpenCL device matches '" + spec + "' (see `gridloc devices`)");
}

std::atomic<int64_t> g_program_builds{0};

// One context per device, shared by every backend on it for the life of the process, with the
// built programs cached by (source hash, options): a second Engine on the same device builds
// nothing.
class DeviceContext {
 public:
  explicit DeviceContext(const cl::Device& device) : device_(device), context_(device) {
    const cl_device_fp_config fp = device.getInfo<CL_DEVICE_SINGLE_FP_CONFIG>();
    options_ = "-cl-std=CL1.2";
    // Correctly rounded division and sqrt make the kernels round exactly like the CPU twins.
    if (fp & CL_FP_CORRECTLY_ROUNDED_DIVIDE_SQRT)
      options_ += " -cl-fp32-correctly-rounded-divide-sqrt";
  }

  const cl::Device& device() const { return device_; }
  const cl::Context& context() const { return context_; }

  // The program of an embedded kernel file (name without .cl), with `defines` ("-D NAME=V ...",
  // the kernels' tunables) added to the build options.
  cl::Program Program(const std::string& name, const std::string& defines = "") {
    for (const auto& s : ocl::EmbeddedKernelSources())
      if (name == s.name) return Build(name, s.source, s.sha256, defines);
    throw Error(ErrorCode::kUnavailable, "no embedded kernel source '" + name + "'");
  }

  // Builds (or finds in the cache) a program; `hash` identifies the source.
  cl::Program Build(const std::string& name, const std::string& source, const std::string& hash,
                    const std::string& defines = "") {
    std::lock_guard<std::mutex> lock(mutex_);
    const std::string options = defines.empty() ? options_ : options_ + " " + defines;
    const std::string key = hash + "|" + options;
    auto it = programs_.find(key);
    if (it != programs_.end()) return it->second;
    ++g_program_builds;
    cl::Program program(context_, source);
    try {
      program.build(std::vector<cl::Device>{device_}, options.c_str());
    } catch (const cl::Error& e) {
      std::string log;
      try {
        log = program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(device_);
      } catch (const cl::Error&) {
      }
      throw Error(ErrorCode::kOpenCl,
                  "building " + name + " failed: " + StatusName(e.err()) + "\n" + log, e.err(),
                  log);
    }
    programs_.emplace(key, program);
    return program;
  }

  static std::shared_ptr<DeviceContext> For(const cl::Device& device) {
    static std::mutex m;
    static std::map<cl_device_id, std::shared_ptr<DeviceContext> > registry;
    std::lock_guard<std::mutex> lock(m);
    auto& slot = registry[device()];
    if (!slot) slot = std::make_shared<DeviceContext>(device);
    return slot;
  }

 private:
  cl::Device device_;
  cl::Context context_;
  std::string options_;
  std::mutex mutex_;
  std::map<std::string, cl::Program> programs_;
};

std::atomic<int64_t> g_pool_allocations{0}, g_pool_bytes{0}, g_host_wrappers{0};

// A device buffer that grows on demand, to the next power of two, and is reused across calls:
// after the first frames no call allocates (OpenClBufferCounters, tested).
class PooledBuffer {
 public:
  cl::Buffer& Get(const cl::Context& ctx, size_t bytes) {
    if (bytes > capacity_ || capacity_ == 0) {  // never a null buffer, even for 0 bytes
      size_t grown = 256;
      while (grown < bytes) grown *= 2;
      buffer_ = cl::Buffer(ctx, CL_MEM_READ_WRITE, grown);
      g_pool_bytes += static_cast<int64_t>(grown - capacity_);
      capacity_ = grown;
      ++g_pool_allocations;
    }
    return buffer_;
  }

 private:
  cl::Buffer buffer_;
  size_t capacity_ = 0;
};

size_t RoundUp(size_t n, size_t m) { return (n + m - 1) / m * m; }

// The device time of every kernel launch (and of every VkFFT transform, between two markers),
// from the queue's profiling events, summed per kernel until Take.
class KernelProfiler {
 public:
  // The event of a command just enqueued (or, with `begin`, the span from begin's end).
  void Record(const char* name, const cl::Event& end, const cl::Event& begin = cl::Event()) {
    pending_.push_back({name, begin, end});
    if (pending_.size() >= kMaxPending) Fold();  // long runs without Take: bounded memory
  }

  std::vector<KernelTime> Take() {
    Fold();
    std::vector<KernelTime> out;
    out.swap(totals_);
    return out;
  }

 private:
  static constexpr size_t kMaxPending = 1024;
  struct Pending {
    const char* name;
    cl::Event begin, end;
  };

  void Fold() {
    for (Pending& p : pending_) {
      p.end.wait();
      const cl_ulong t1 = p.end.getProfilingInfo<CL_PROFILING_COMMAND_END>();
      const cl_ulong t0 = p.begin() != nullptr
                              ? p.begin.getProfilingInfo<CL_PROFILING_COMMAND_END>()
                              : p.end.getProfilingInfo<CL_PROFILING_COMMAND_START>();
      internal::AddKernelTime(&totals_, p.name, 1,
                              t1 > t0 ? 1e-6 * static_cast<double>(t1 - t0) : 0.0);
    }
    pending_.clear();
  }

  std::vector<Pending> pending_;
  std::vector<KernelTime> totals_;
};

// The largest power-of-two multiple of a kernel's preferred work-group size multiple up to
// `target` work-items (and the kernel's limit).
size_t PreferredGroup(const cl::Kernel& kernel, const cl::Device& device, size_t target) {
  const size_t most = kernel.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(device);
  size_t group = std::max<size_t>(
      1, kernel.getWorkGroupInfo<CL_KERNEL_PREFERRED_WORK_GROUP_SIZE_MULTIPLE>(device));
  while (group * 2 <= std::min(most, target)) group *= 2;
  return std::min(group, most);
}

// The work-group size of a kernel's 1D launches: GRIDLOC_WORK_GROUP=N (a tunable, on any
// device), else PreferredGroup on GPUs, and 0 on CPU devices: the runtime's choice (PoCL runs a
// group's work-items as vectorized loops and sizes the groups itself).
size_t GroupSize(const cl::Kernel& kernel, const cl::Device& device, size_t target) {
  if (const char* env = std::getenv("GRIDLOC_WORK_GROUP")) {
    char* end = nullptr;
    const long n = std::strtol(env, &end, 10);
    if (end == env || *end != '\0' || n <= 0)
      throw Error(ErrorCode::kInvalidArgument,
                  std::string("GRIDLOC_WORK_GROUP must be a positive number of work-items, not '") +
                      env + "'");
    return std::min(static_cast<size_t>(n),
                    kernel.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(device));
  }
  if (device.getInfo<CL_DEVICE_TYPE>() & CL_DEVICE_TYPE_CPU) return 0;
  return PreferredGroup(kernel, device, target);
}

// A kernel with its name (what the profiler records) and the work-group size of its 1D launches
// (GroupSize, 128 work-items on GPUs: four warps / two wavefronts).
struct DeviceKernel {
  DeviceKernel() = default;
  DeviceKernel(const cl::Program& program, const char* kernel_name, const cl::Device& device,
               size_t target = 128)
      : kernel(program, kernel_name), name(kernel_name), group(GroupSize(kernel, device, target)) {}
  cl::Kernel kernel;
  const char* name = "";
  size_t group = 0;  // 0: the runtime's choice
};

// Enqueues a kernel over a global (and local) range and records its event.
void Launch(cl::CommandQueue& queue, KernelProfiler& profiler, const DeviceKernel& k,
            const cl::NDRange& global, const cl::NDRange& local) {
  cl::Event event;
  queue.enqueueNDRangeKernel(k.kernel, cl::NullRange, global, local, nullptr, &event);
  profiler.Record(k.name, event);
}

// One work-item per item (the kernels return past the last): the range rounded up to the
// kernel's work-group size, or to 64 under the runtime's choice.
void Launch(cl::CommandQueue& queue, KernelProfiler& profiler, const DeviceKernel& k,
            size_t items) {
  if (k.group > 0)
    Launch(queue, profiler, k, cl::NDRange(RoundUp(items, k.group)), cl::NDRange(k.group));
  else
    Launch(queue, profiler, k, cl::NDRange(RoundUp(items, 64)), cl::NullRange);
}

// Sets a kernel's arguments in order.
template <typename... Args>
void SetArgs(DeviceKernel& k, const Args&... args) {
  cl_uint index = 0;
  (k.kernel.setArg(index++, args), ...);
}

// GRIDLOC_OPENCL_COPY=1 forces the copying path on unified-memory devices (to test it on PoCL).
bool EnvFlag(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr && std::string(v) == "1";
}

#ifdef GRIDLOC_HAVE_VKFFT
// 2D complex FFTs through VkFFT's OpenCL backend (it generates and builds its kernels when a
// plan is made): in place on a buffer of `batch` width x height images, the inverse normalized
// by 1 / (width height). One plan per (width, height, batch), the last kMaxPlans kept.
class VkFftPlans {
 public:
  VkFftPlans(const cl::Context& context, const cl::Device& device)
      : context_(context()), device_(device()) {}
  ~VkFftPlans() {
    for (Plan& p : plans_) deleteVkFFT(p.app.get());
  }
  VkFftPlans(const VkFftPlans&) = delete;
  VkFftPlans& operator=(const VkFftPlans&) = delete;

  void Run(cl::CommandQueue& queue, KernelProfiler& profiler, const cl::Buffer& buffer, int width,
           int height, int batch, int sign) {
    Plan& plan = Find(width, height, batch);
    cl::Event begin, end;
    queue.enqueueMarkerWithWaitList(nullptr, &begin);
    cl_command_queue q = queue();
    cl_mem b = buffer();
    VkFFTLaunchParams launch = {};
    launch.commandQueue = &q;
    launch.buffer = &b;
    const VkFFTResult r = VkFFTAppend(plan.app.get(), sign, &launch);
    if (r != VKFFT_SUCCESS)
      throw Error(ErrorCode::kOpenCl, "VkFFT: launching a " + std::to_string(width) + " x " +
                                          std::to_string(height) + " FFT failed with code " +
                                          std::to_string(static_cast<int>(r)));
    queue.enqueueMarkerWithWaitList(nullptr, &end);
    profiler.Record("vkfft", end, begin);
  }

 private:
  static constexpr size_t kMaxPlans = 8;
  struct Plan {
    int width, height, batch;
    uint64_t bytes;
    std::unique_ptr<VkFFTApplication> app;
  };

  Plan& Find(int width, int height, int batch) {
    for (size_t i = 0; i < plans_.size(); ++i) {
      if (plans_[i].width == width && plans_[i].height == height && plans_[i].batch == batch) {
        std::rotate(plans_.begin(), plans_.begin() + i, plans_.begin() + i + 1);
        return plans_.front();
      }
    }
    if (plans_.size() == kMaxPlans) {
      deleteVkFFT(plans_.back().app.get());
      plans_.pop_back();
    }
    Plan p{width, height, batch, 8ull * width * height * batch,
           std::make_unique<VkFFTApplication>()};
    *p.app = {};
    VkFFTConfiguration c = {};
    c.FFTdim = 2;
    c.size[0] = static_cast<uint64_t>(width);
    c.size[1] = static_cast<uint64_t>(height);
    c.numberBatches = static_cast<uint64_t>(batch);
    c.normalize = 1;
    c.useLUT = 1;  // twiddles from a table computed in double, not sincos in float
    c.device = &device_;
    c.context = &context_;
    c.bufferSize = &p.bytes;
    const VkFFTResult r = initializeVkFFT(p.app.get(), c);
    if (r != VKFFT_SUCCESS)
      throw Error(ErrorCode::kOpenCl,
                  "VkFFT: making the plan of a " + std::to_string(width) + " x " +
                      std::to_string(height) + " x " + std::to_string(batch) +
                      " FFT failed with code " + std::to_string(static_cast<int>(r)) +
                      " (GRIDLOC_FFT=stockham runs gridloc's own FFT kernels instead)");
    plans_.insert(plans_.begin(), std::move(p));
    return plans_.front();
  }

  cl_context context_;  // VkFFT keeps pointers to these two
  cl_device_id device_;
  std::vector<Plan> plans_;  // most recently used first
};
#endif  // GRIDLOC_HAVE_VKFFT

// The spectral stages (kernels/spectral.cl) on one queue: the batch's images and tables are
// uploaded once per call, the spectra and correlation surfaces stay on the device between the
// stages, and only the per-row peak statistics, the windows around the peaks and the upsampled
// samples come back.
class OpenClSpectral final : public internal::SpectralStages {
 public:
  OpenClSpectral(std::shared_ptr<DeviceContext> ctx, const cl::CommandQueue& queue,
                 std::shared_ptr<KernelProfiler> profiler)
      : ctx_(std::move(ctx)), queue_(queue), profiler_(std::move(profiler)) {
    cl::Program program = ctx_->Program("spectral");
    const cl::Device& d = ctx_->device();
    pack_ = DeviceKernel(program, "gl_spectral_pack", d);
    fft_ = DeviceKernel(program, "gl_fft_rows", d);
    cross_ = DeviceKernel(program, "gl_cross_power", d);
    peak_rows_ = DeviceKernel(program, "gl_peak_rows", d);
    gather_ = DeviceKernel(program, "gl_gather_peak", d);
    up_rows_ = DeviceKernel(program, "gl_dft_upsample_rows", d);
    up_cols_ = DeviceKernel(program, "gl_dft_upsample_cols", d);
    magnitude_ = DeviceKernel(program, "gl_magnitude_spectra", d);
    polar_ = DeviceKernel(program, "gl_polar_resample", d);
    local_bytes_ = d.getInfo<CL_DEVICE_LOCAL_MEM_SIZE>();
    size_t wg = std::min(d.getInfo<CL_DEVICE_MAX_WORK_GROUP_SIZE>(),
                         fft_.kernel.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(d));
    fft_group_ = 1;
    while (fft_group_ * 2 <= std::min<size_t>(wg, 256)) fft_group_ *= 2;
#ifdef GRIDLOC_HAVE_VKFFT
    const char* fft = std::getenv("GRIDLOC_FFT");
    if (fft == nullptr || std::string(fft) != "stockham")
      vkfft_ = std::make_unique<VkFftPlans>(ctx_->context(), ctx_->device());
#endif
  }

  void Correlate(const internal::SpectralInput& in, internal::SpectralOutput* out) override {
    try {
      const auto& c = ctx_->context();
      const GlSpectralParams& p = in.params;
      const size_t plane = static_cast<size_t>(p.width) * p.height;
      const size_t spectra = plane * gl_spectrum_planes(&p);
      const int sw = gl_surface_width(&p), sh = gl_surface_height(&p);
      const size_t surfaces = static_cast<size_t>(sw) * sh * gl_correlation_planes(&p);
      Forward(in);
      cl::Buffer& q = q_.Get(c, 2 * surfaces * sizeof(float));
      cl::Buffer& corr = corr_.Get(c, 2 * surfaces * sizeof(float));
      SetArgs(cross_, p, spectrum_.Get(c, 0), pairs_.Get(c, 0), lx_.Get(c, 0), ly_.Get(c, 0), q);
      Launch(queue_, *profiler_, cross_, surfaces);
      Fft2d(q, corr, sw, sh, gl_correlation_planes(&p), +1, 1 << p.decimate);
      if (out->keep_stages) {
        for (auto [buffer, host, size] : {std::make_tuple(&z_, &out->packed, spectra),
                                          std::make_tuple(&spectrum_, &out->spectrum, spectra),
                                          std::make_tuple(&q_, &out->cross_power, surfaces),
                                          std::make_tuple(&corr_, &out->correlation, surfaces)}) {
          host->resize(2 * size);
          queue_.enqueueReadBuffer(buffer->Get(c, 0), CL_FALSE, 0, 2 * size * sizeof(float),
                                   host->data());
        }
        queue_.finish();
      }
    } catch (const cl::Error& e) {
      throw ToError(e, "phase_correlate");
    }
  }

  void PeakRows(const internal::SpectralInput& in, std::vector<float>* stats,
                std::vector<int32_t>* arg) override {
    try {
      const auto& c = ctx_->context();
      const size_t rows = static_cast<size_t>(in.params.num_pairs) * gl_surface_height(&in.params);
      cl::Buffer& s = row_stats_.Get(c, 3 * rows * sizeof(float));
      cl::Buffer& a = row_arg_.Get(c, rows * sizeof(int32_t));
      SetArgs(peak_rows_, in.params, corr_.Get(c, 0), s, a);
      Launch(queue_, *profiler_, peak_rows_, rows);
      stats->resize(3 * rows);
      arg->resize(rows);
      queue_.enqueueReadBuffer(s, CL_FALSE, 0, 3 * rows * sizeof(float), stats->data());
      queue_.enqueueReadBuffer(a, CL_TRUE, 0, rows * sizeof(int32_t), arg->data());
    } catch (const cl::Error& e) {
      throw ToError(e, "peak_rows");
    }
  }

  void GatherPeaks(const internal::SpectralInput& in, const std::vector<int32_t>& peaks, int radius,
                   std::vector<float>* window) override {
    try {
      const auto& c = ctx_->context();
      const size_t total =
          static_cast<size_t>(in.params.num_pairs) * (2 * radius + 1) * (2 * radius + 1);
      cl::Buffer& pk = peaks_.Get(c, peaks.size() * sizeof(int32_t));
      cl::Buffer& win = window_.Get(c, total * sizeof(float));
      queue_.enqueueWriteBuffer(pk, CL_FALSE, 0, peaks.size() * sizeof(int32_t), peaks.data());
      SetArgs(gather_, in.params, corr_.Get(c, 0), pk, cl_int{radius}, win);
      Launch(queue_, *profiler_, gather_, total);
      window->resize(total);
      queue_.enqueueReadBuffer(win, CL_TRUE, 0, total * sizeof(float), window->data());
    } catch (const cl::Error& e) {
      throw ToError(e, "gather_peak");
    }
  }

  void Upsample(const GlUpsampleParams& p, const std::vector<float>& kx,
                const std::vector<float>& ky, std::vector<float>* samples) override {
    try {
      const auto& c = ctx_->context();
      const size_t rows = static_cast<size_t>(p.num_pairs) * p.count_y * p.samples;
      const size_t total = static_cast<size_t>(p.num_pairs) * p.samples * p.samples;
      cl::Buffer& bx = up_kx_.Get(c, kx.size() * sizeof(float));
      cl::Buffer& by = up_ky_.Get(c, ky.size() * sizeof(float));
      cl::Buffer& t = up_t_.Get(c, 2 * rows * sizeof(float));
      cl::Buffer& o = up_out_.Get(c, total * sizeof(float));
      queue_.enqueueWriteBuffer(bx, CL_FALSE, 0, kx.size() * sizeof(float), kx.data());
      queue_.enqueueWriteBuffer(by, CL_FALSE, 0, ky.size() * sizeof(float), ky.data());
      SetArgs(up_rows_, p, q_.Get(c, 0), bx, t);
      Launch(queue_, *profiler_, up_rows_, rows);
      SetArgs(up_cols_, p, t, by, o);
      Launch(queue_, *profiler_, up_cols_, total);
      samples->resize(total);
      queue_.enqueueReadBuffer(o, CL_TRUE, 0, total * sizeof(float), samples->data());
    } catch (const cl::Error& e) {
      throw ToError(e, "dft_upsample");
    }
  }

  void Polar(const internal::SpectralInput& in, const internal::PolarRequest& r,
             internal::PolarOutput* out) {
    try {
      const auto& c = ctx_->context();
      const GlSpectralParams& p = in.params;
      const size_t total = static_cast<size_t>(p.num_pairs) * p.width * p.height;
      const size_t polar_n =
          static_cast<size_t>(r.params.images) * r.params.angles * r.params.radii;
      Forward(in);
      cl::Buffer& hx = hx_.Get(c, r.hx.size() * sizeof(float));
      cl::Buffer& hy = hy_.Get(c, r.hy.size() * sizeof(float));
      cl::Buffer& trig = trig_.Get(c, r.trig.size() * sizeof(float));
      cl::Buffer& mag = mag_.Get(c, 2 * total * sizeof(float));
      cl::Buffer& polar = polar_out_.Get(c, polar_n * sizeof(float));
      queue_.enqueueWriteBuffer(hx, CL_FALSE, 0, r.hx.size() * sizeof(float), r.hx.data());
      queue_.enqueueWriteBuffer(hy, CL_FALSE, 0, r.hy.size() * sizeof(float), r.hy.data());
      queue_.enqueueWriteBuffer(trig, CL_FALSE, 0, r.trig.size() * sizeof(float), r.trig.data());
      SetArgs(magnitude_, p, spectrum_.Get(c, 0), pairs_.Get(c, 0), hx, hy, mag);
      Launch(queue_, *profiler_, magnitude_, total);
      SetArgs(polar_, r.params, mag, trig, polar);
      Launch(queue_, *profiler_, polar_, polar_n);
      out->polar.resize(polar_n);
      if (out->keep_stages) {
        out->magnitude.resize(2 * total);
        queue_.enqueueReadBuffer(mag, CL_FALSE, 0, 2 * total * sizeof(float),
                                 out->magnitude.data());
      }
      queue_.enqueueReadBuffer(polar, CL_TRUE, 0, polar_n * sizeof(float), out->polar.data());
    } catch (const cl::Error& e) {
      throw ToError(e, "polar_spectra");
    }
  }

 private:
  // Uploads the batch's images and tables, runs gl_spectral_pack into z_ and the forward FFT
  // into spectrum_.
  void Forward(const internal::SpectralInput& in) {
    const auto& c = ctx_->context();
    const GlSpectralParams& p = in.params;
    const size_t plane = static_cast<size_t>(p.width) * p.height;
    const size_t total = plane * gl_spectrum_planes(&p);
    auto upload = [&](PooledBuffer& pool, const void* data, size_t bytes) -> cl::Buffer& {
      cl::Buffer& b = pool.Get(c, bytes);
      queue_.enqueueWriteBuffer(b, CL_FALSE, 0, bytes, data);
      return b;
    };
    cl::Buffer& refs = upload(refs_, in.references, in.num_references * plane * sizeof(float));
    cl::Buffer& movs = upload(movs_, in.moving, in.num_moving * plane * sizeof(float));
    cl::Buffer& wx = upload(wx_, in.slot_wx.data(), in.slot_wx.size() * sizeof(float));
    cl::Buffer& wy = upload(wy_, in.slot_wy.data(), in.slot_wy.size() * sizeof(float));
    cl::Buffer& slots = upload(slots_, in.slots.data(), in.slots.size() * sizeof(int32_t));
    cl::Buffer& slot_f = upload(slot_f_, in.slot_f.data(), in.slot_f.size() * sizeof(float));
    upload(pairs_, in.pairs.data(), in.pairs.size() * sizeof(int32_t));
    upload(lx_, in.lowpass_x.data(), in.lowpass_x.size() * sizeof(float));
    upload(ly_, in.lowpass_y.data(), in.lowpass_y.size() * sizeof(float));
    upload(tw_x_, in.twiddle_x.data(), in.twiddle_x.size() * sizeof(float));
    upload(tw_y_, in.twiddle_y.data(), in.twiddle_y.size() * sizeof(float));
    cl::Buffer& z = z_.Get(c, 2 * total * sizeof(float));
    SetArgs(pack_, p, refs, movs, wx, wy, slots, slot_f, z);
    Launch(queue_, *profiler_, pack_, total);
    Fft2d(z, spectrum_.Get(c, 2 * total * sizeof(float)), p.width, p.height, gl_spectrum_planes(&p),
          -1);
  }

  // The 2D FFT of `images` width x height images from src to dst, sign -1 forward, +1 inverse
  // (normalized by 1 / (width height)): VkFFT in place on dst after a copy, or (GRIDLOC_FFT=
  // stockham, or built without VkFFT) two gl_fft_rows passes (rows, then the columns of the
  // transposed result) through fft_tmp_; the twiddle tables of tw_x_ and tw_y_ must be current,
  // for sides `twiddle_step` times these (the batch's image sides).
  void Fft2d(const cl::Buffer& src, const cl::Buffer& dst, int width, int height, int images,
             int sign, int twiddle_step = 1) {
    const auto& c = ctx_->context();
    const size_t total = static_cast<size_t>(width) * height * images;
#ifdef GRIDLOC_HAVE_VKFFT
    if (vkfft_) {
      queue_.enqueueCopyBuffer(src, dst, 0, 0, 2 * total * sizeof(float));
      vkfft_->Run(queue_, *profiler_, dst, width, height, images, sign);
      return;
    }
#endif
    cl::Buffer& tmp = fft_tmp_.Get(c, 2 * total * sizeof(float));
    struct Pass {
      int n, rows;
      const cl::Buffer* in;
      const cl::Buffer* out;
      PooledBuffer* twiddle;
      float scale;
    };
    const float scale =
        sign > 0 ? static_cast<float>(1.0 / (static_cast<double>(width) * height)) : 1.0f;
    const Pass passes[2] = {{width, height, &src, &tmp, &tw_x_, 1.0f},
                            {height, width, &tmp, &dst, &tw_y_, scale}};
    for (const Pass& pass : passes) {
      const size_t local = 2 * static_cast<size_t>(pass.n) * 2 * sizeof(float);
      if (local > local_bytes_)
        throw Error(ErrorCode::kInvalidArgument,
                    "phase correlation: an FFT of " + std::to_string(pass.n) + " points needs " +
                        std::to_string(local) + " bytes of local memory, the device has " +
                        std::to_string(local_bytes_));
      GlFftParams fp{};
      fp.n = pass.n;
      while ((1 << fp.log2n) < pass.n) ++fp.log2n;
      fp.rows = pass.rows;
      fp.sign = sign;
      fp.transpose = 1;
      fp.scale = pass.scale;
      fp.twiddle_step = twiddle_step;
      const size_t group = std::min<size_t>(fft_group_, pass.n / 4);
      SetArgs(fft_, fp, *pass.in, *pass.out, pass.twiddle->Get(c, 0), cl::Local(local));
      Launch(queue_, *profiler_, fft_, cl::NDRange(group * pass.rows * images), cl::NDRange(group));
    }
  }

  std::shared_ptr<DeviceContext> ctx_;
  cl::CommandQueue queue_;
  std::shared_ptr<KernelProfiler> profiler_;
  DeviceKernel pack_, fft_, cross_, peak_rows_, gather_, up_rows_, up_cols_, magnitude_, polar_;
  size_t local_bytes_ = 0;
  size_t fft_group_ = 1;               // work-items per FFT row (a power of two, at most 256)
#ifdef GRIDLOC_HAVE_VKFFT
  std::unique_ptr<VkFftPlans> vkfft_;  // null: gl_fft_rows
#endif
  PooledBuffer refs_, movs_, wx_, wy_, slots_, slot_f_, pairs_, tw_x_, tw_y_, z_, spectrum_,
      fft_tmp_;
  PooledBuffer q_, corr_, row_stats_, row_arg_, peaks_, window_, up_kx_, up_ky_, up_t_, up_out_;
  PooledBuffer lx_, ly_, hx_, hy_, trig_, mag_, polar_out_;
};

class OpenClBackend final : public internal::Backend {
 public:
  explicit OpenClBackend(const FoundDevice& found)
      : info_(found.info), ctx_(DeviceContext::For(found.device)) {
    // Profiling events give every frame its per-kernel device times (KernelProfiler).
    queue_ = cl::CommandQueue(ctx_->context(), ctx_->device(), CL_QUEUE_PROFILING_ENABLE);
    unified_ =
        !EnvFlag("GRIDLOC_OPENCL_COPY") && ctx_->device().getInfo<CL_DEVICE_HOST_UNIFIED_MEMORY>();
    cl::Program weight = ctx_->Program("weight_points");  // kernels/weight_points.cl
    cl::Program raster = ctx_->Program("rasterize");
    const cl::Device& d = ctx_->device();
    scatter_ = DeviceKernel(weight, "gl_range_image_scatter", d);
    weight_ = DeviceKernel(weight, "gl_weight_points", d);
    rasterize_ = DeviceKernel(raster, "gl_rasterize_points", d);
    finalize_ = DeviceKernel(raster, "gl_finalize_grid", d);
    // Candidate scoring: on GPUs (or with GRIDLOC_SCORE_TILED=1, for the parity tests) the
    // local-memory tiled kernel, its work-group a multiple of the device's preferred size (at
    // least one, also on CPU devices) and its tile as many points as a quarter of the local
    // memory holds (at most 1024).
    tiled_ = info_.type == "GPU" || EnvFlag("GRIDLOC_SCORE_TILED");
    const size_t local_mem = d.getInfo<CL_DEVICE_LOCAL_MEM_SIZE>();
    const size_t tile = std::clamp<size_t>(local_mem / 4 / (3 * sizeof(cl_int)), 16, 1024);
    cl::Program score = ctx_->Program(
        "score_candidates", tiled_ ? "-D GL_SCORE_TILE=" + std::to_string(tile) : std::string());
    rotate_ = DeviceKernel(score, "gl_rotate_points", d);
    score_ = DeviceKernel(score, tiled_ ? "gl_score_candidates_tiled" : "gl_score_candidates", d);
    score_list_ = DeviceKernel(score, "gl_score_candidate_list", d);
    if (tiled_ && score_.group == 0) score_.group = PreferredGroup(score_.kernel, d, 128);
    spectral_ = std::make_unique<OpenClSpectral>(ctx_, queue_, profiler_);
  }

  std::string kind() const override { return "opencl"; }
  std::string device_type() const override { return info_.type; }
  std::vector<KernelTime> TakeKernelTimes() override { return profiler_->Take(); }
  std::string name() const override { return "opencl: " + info_.platform + " / " + info_.name; }

  void WeightPoints(const internal::PreparedScan& in, internal::DenseWeights* out) override {
    try {
      const auto& c = ctx_->context();
      const size_t n = static_cast<size_t>(in.params.num_points);
      const size_t cells = static_cast<size_t>(in.params.num_rows) * in.params.azimuth_bins;
      cl::Buffer& points = points_.Get(c, in.points.size() * sizeof(float));
      cl::Buffer& rows = rows_.Get(c, in.rows.size() * sizeof(int32_t));
      cl::Buffer& border = border_.Get(c, in.border_xy.size() * sizeof(float));
      cl::Buffer& row_params = row_params_.Get(c, in.row_params.size() * sizeof(float));
      cl::Buffer& image = image_.Get(c, cells * sizeof(uint64_t));
      cl::Buffer& xyzw = xyzw_.Get(c, cells * 4 * sizeof(float));
      cl::Buffer& flags = flags_.Get(c, cells);
      queue_.enqueueWriteBuffer(points, CL_FALSE, 0, in.points.size() * sizeof(float),
                                in.points.data());
      queue_.enqueueWriteBuffer(rows, CL_FALSE, 0, in.rows.size() * sizeof(int32_t),
                                in.rows.data());
      queue_.enqueueWriteBuffer(border, CL_FALSE, 0, in.border_xy.size() * sizeof(float),
                                in.border_xy.data());
      queue_.enqueueWriteBuffer(row_params, CL_FALSE, 0, in.row_params.size() * sizeof(float),
                                in.row_params.data());
      queue_.enqueueFillBuffer(image, static_cast<cl_ulong>(GL_EMPTY_KEY), 0,
                               cells * sizeof(uint64_t));

      SetArgs(scatter_, in.params, points, rows, border, image);
      Launch(queue_, *profiler_, scatter_, n);

      SetArgs(weight_, in.params, points, image, row_params, xyzw, flags);
      Launch(queue_, *profiler_, weight_, cells);

      out->xyzw.resize(4 * cells);
      out->flags.resize(cells);
      if (out->keep_image) {
        out->image.resize(cells);
        queue_.enqueueReadBuffer(image, CL_FALSE, 0, cells * sizeof(uint64_t), out->image.data());
      }
      queue_.enqueueReadBuffer(xyzw, CL_FALSE, 0, cells * 4 * sizeof(float), out->xyzw.data());
      queue_.enqueueReadBuffer(flags, CL_TRUE, 0, cells, out->flags.data());
    } catch (const cl::Error& e) {
      throw ToError(e, "weight_points");
    }
  }

  int64_t RasterizePoints(const GlRasterParams& params, const float* points4,
                          const internal::GridWindow& window, Grid* grid) override {
    try {
      const auto& c = ctx_->context();
      const size_t n = static_cast<size_t>(params.num_points);
      GridBuffers g = Accumulators(grid, window);
      cl::Buffer& points = raster_points_.Get(c, n * 4 * sizeof(float));
      cl::Buffer& dropped = dropped_.Get(c, sizeof(int32_t));
      queue_.enqueueWriteBuffer(points, CL_FALSE, 0, n * 4 * sizeof(float), points4);
      queue_.enqueueFillBuffer(dropped, cl_int{0}, 0, sizeof(int32_t));
      SetArgs(rasterize_, params, points, g.count, g.weight_q, g.zmax, g.zmin, dropped);
      Launch(queue_, *profiler_, rasterize_, n);
      ReturnAccumulators(g, grid, window);
      int32_t n_dropped = 0;
      queue_.enqueueReadBuffer(dropped, CL_TRUE, 0, sizeof(int32_t), &n_dropped);
      return n_dropped;
    } catch (const cl::Error& e) {
      throw ToError(e, "rasterize_points");
    }
  }

  void FinalizeGrid(const GlFinalizeParams& params, Grid* grid) override {
    try {
      const size_t cells = static_cast<size_t>(grid->cells());
      const internal::GridWindow all = internal::GridWindow::Full(grid->geometry());
      GridBuffers g = Accumulators(grid, all);
      cl::Buffer value = unified_ ? HostBuffer(grid->value().data(), cells, CL_MEM_WRITE_ONLY)
                                  : value_.Get(ctx_->context(), cells);
      SetArgs(finalize_, params, g.count, g.weight_q, g.zmax, g.zmin, value);
      Launch(queue_, *profiler_, finalize_, cells);
      if (unified_)
        Sync(value, cells);
      else
        queue_.enqueueReadBuffer(value, CL_TRUE, 0, cells, grid->value().data());
    } catch (const cl::Error& e) {
      throw ToError(e, "finalize_grid");
    }
  }

  void ScoreCandidates(const internal::PreparedMatch& in, const LikelihoodField& field,
                       internal::CandidateScores* out) override {
    try {
      const auto& c = ctx_->context();
      const GlScoreParams& p = in.params;
      const size_t n = static_cast<size_t>(p.num_points);
      const size_t rotated = static_cast<size_t>(p.num_angles) * n;
      const size_t candidates = static_cast<size_t>(p.num_candidates);
      const size_t field_bytes = static_cast<size_t>(field.cells()) * sizeof(uint16_t);
      cl::Buffer& points = match_points_.Get(c, in.points4.size() * sizeof(float));
      cl::Buffer& trig = trig_.Get(c, in.trig.size() * sizeof(float));
      cl::Buffer& wq = wq_.Get(c, in.wq.size() * sizeof(int32_t));
      cl::Buffer& cells = cells_.Get(c, 2 * rotated * sizeof(int32_t));
      cl::Buffer& scores = scores_.Get(c, candidates * sizeof(int64_t));
      queue_.enqueueWriteBuffer(points, CL_FALSE, 0, in.points4.size() * sizeof(float),
                                in.points4.data());
      queue_.enqueueWriteBuffer(trig, CL_FALSE, 0, in.trig.size() * sizeof(float), in.trig.data());
      queue_.enqueueWriteBuffer(wq, CL_FALSE, 0, in.wq.size() * sizeof(int32_t), in.wq.data());
      // The field in place on unified memory (it is page-aligned), else copied each call.
      cl::Buffer field_buffer;
      if (unified_) {
        field_buffer =
            HostBuffer(const_cast<uint16_t*>(field.value.data()), field_bytes, CL_MEM_READ_ONLY);
      } else {
        field_buffer = field_.Get(c, field_bytes);
        queue_.enqueueWriteBuffer(field_buffer, CL_FALSE, 0, field_bytes, field.value.data());
      }

      SetArgs(rotate_, p, points, trig, cells);
      Launch(queue_, *profiler_, rotate_, rotated);
      SetArgs(score_, p, cells, wq, field_buffer, scores);
      if (tiled_) {
        const size_t per_angle = static_cast<size_t>(p.nx) * p.ny;
        Launch(queue_, *profiler_, score_,
               cl::NDRange(RoundUp(per_angle, score_.group), static_cast<size_t>(p.num_angles)),
               cl::NDRange(score_.group, 1));
      } else {
        Launch(queue_, *profiler_, score_, static_cast<size_t>(gl_score_run_items(&p)));
      }
      out->scores.resize(candidates);
      if (out->keep_cells) {
        out->cells.resize(2 * rotated);
        queue_.enqueueReadBuffer(cells, CL_FALSE, 0, 2 * rotated * sizeof(int32_t),
                                 out->cells.data());
      }
      queue_.enqueueReadBuffer(scores, CL_TRUE, 0, candidates * sizeof(int64_t),
                               out->scores.data());
    } catch (const cl::Error& e) {
      throw ToError(e, "score_candidates");
    }
  }

  void BeginCandidateSearch(const internal::PreparedMatch& in,
                            const LikelihoodPyramid& pyramid) override {
    try {
      const auto& c = ctx_->context();
      search_params_ = in.params;
      const size_t rotated = static_cast<size_t>(in.params.num_angles) * in.params.num_points;
      cl::Buffer& points = match_points_.Get(c, in.points4.size() * sizeof(float));
      cl::Buffer& trig = trig_.Get(c, in.trig.size() * sizeof(float));
      cl::Buffer& wq = wq_.Get(c, in.wq.size() * sizeof(int32_t));
      cl::Buffer& cells = cells_.Get(c, 2 * rotated * sizeof(int32_t));
      queue_.enqueueWriteBuffer(points, CL_FALSE, 0, in.points4.size() * sizeof(float),
                                in.points4.data());
      queue_.enqueueWriteBuffer(trig, CL_FALSE, 0, in.trig.size() * sizeof(float), in.trig.data());
      queue_.enqueueWriteBuffer(wq, CL_FALSE, 0, in.wq.size() * sizeof(int32_t), in.wq.data());
      SetArgs(rotate_, in.params, points, trig, cells);
      Launch(queue_, *profiler_, rotate_, rotated);
      // Each level once: in place on unified memory (page-aligned arrays), else copied.
      levels_.clear();
      level_size_.clear();
      for (const LikelihoodLevel& lv : pyramid.levels) {
        const size_t bytes = lv.value.size() * sizeof(uint16_t);
        if (unified_) {
          levels_.push_back(
              HostBuffer(const_cast<uint16_t*>(lv.value.data()), bytes, CL_MEM_READ_ONLY));
        } else {
          levels_.emplace_back(c, CL_MEM_READ_ONLY, bytes);
          queue_.enqueueWriteBuffer(levels_.back(), CL_FALSE, 0, bytes, lv.value.data());
        }
        level_size_.emplace_back(lv.width, lv.height);
      }
      queue_.finish();
    } catch (const cl::Error& e) {
      throw ToError(e, "begin_candidate_search");
    }
  }

  void ScoreCandidateList(int level, const std::vector<int32_t>& list,
                          std::vector<int64_t>* scores) override {
    try {
      const auto& c = ctx_->context();
      GlScoreParams p = search_params_;
      p.width = level_size_.at(level).first;
      p.height = level_size_.at(level).second;
      const size_t n = list.size() / 4;
      p.num_candidates = static_cast<int32_t>(n);
      scores->resize(n);
      if (n == 0) return;
      cl::Buffer& buf = list_.Get(c, list.size() * sizeof(int32_t));
      cl::Buffer& out = scores_.Get(c, n * sizeof(int64_t));
      queue_.enqueueWriteBuffer(buf, CL_FALSE, 0, list.size() * sizeof(int32_t), list.data());
      // cells_ and wq_ hold what BeginCandidateSearch put there (Get never shrinks a buffer).
      SetArgs(score_list_, p, cells_.Get(c, 0), wq_.Get(c, 0), levels_.at(level), buf, out);
      Launch(queue_, *profiler_, score_list_, n);
      queue_.enqueueReadBuffer(out, CL_TRUE, 0, n * sizeof(int64_t), scores->data());
    } catch (const cl::Error& e) {
      throw ToError(e, "score_candidate_list");
    }
  }

  void PhaseCorrelate(const internal::SpectralInput& in, internal::SpectralOutput* out) override {
    internal::RunPhaseCorrelation(spectral_.get(), in, out);
  }

  void PolarSpectra(const internal::SpectralInput& in, const internal::PolarRequest& request,
                    internal::PolarOutput* out) override {
    spectral_->Polar(in, request, out);
  }

 private:
  struct GridBuffers {
    cl::Buffer count, weight_q, zmax, zmin;
  };

  // A buffer over host memory: on a device that shares memory with the host (PoCL, integrated
  // GPUs) the kernels then work on the grid in place and nothing is copied.
  cl::Buffer HostBuffer(void* data, size_t bytes, cl_mem_flags access) {
    ++g_host_wrappers;
    return cl::Buffer(ctx_->context(), access | CL_MEM_USE_HOST_PTR, bytes, data);
  }

  // Makes the host copy of a host-pointer buffer current (no copy on unified memory).
  void Sync(const cl::Buffer& b, size_t bytes) {
    void* p = queue_.enqueueMapBuffer(b, CL_TRUE, CL_MAP_READ, 0, bytes);
    queue_.enqueueUnmapMemObject(b, p);
  }

  // Row-pitched copy of the window of one accumulator array (elem bytes per cell) to or from
  // the device buffer of the whole grid.
  void CopyWindow(bool to_device, const cl::Buffer& b, void* host, size_t elem, const Grid& grid,
                  const internal::GridWindow& w) {
    const size_t pitch = static_cast<size_t>(grid.geometry().width) * elem;
    const cl::array<size_t, 3> origin = {static_cast<size_t>(w.x0) * elem,
                                         static_cast<size_t>(w.y0), 0};
    const cl::array<size_t, 3> region = {static_cast<size_t>(w.w) * elem, static_cast<size_t>(w.h),
                                         1};
    if (to_device)
      queue_.enqueueWriteBufferRect(b, CL_FALSE, origin, origin, region, pitch, 0, pitch, 0, host);
    else
      queue_.enqueueReadBufferRect(b, CL_FALSE, origin, origin, region, pitch, 0, pitch, 0, host);
  }

  // The grid's accumulators on the device: the host arrays themselves on unified memory, else
  // pooled device buffers of the whole grid into which only `window` is copied.
  GridBuffers Accumulators(Grid* grid, const internal::GridWindow& window) {
    const size_t cells = static_cast<size_t>(grid->cells());
    if (unified_) {
      return {HostBuffer(grid->count().data(), cells * 4, CL_MEM_READ_WRITE),
              HostBuffer(grid->weight_q().data(), cells * 8, CL_MEM_READ_WRITE),
              HostBuffer(grid->zmax_q().data(), cells * 4, CL_MEM_READ_WRITE),
              HostBuffer(grid->zmin_q().data(), cells * 4, CL_MEM_READ_WRITE)};
    }
    const auto& c = ctx_->context();
    GridBuffers g{count_.Get(c, cells * 4), weight_q_.Get(c, cells * 8), zmax_.Get(c, cells * 4),
                  zmin_.Get(c, cells * 4)};
    CopyWindow(true, g.count, grid->count().data(), 4, *grid, window);
    CopyWindow(true, g.weight_q, grid->weight_q().data(), 8, *grid, window);
    CopyWindow(true, g.zmax, grid->zmax_q().data(), 4, *grid, window);
    CopyWindow(true, g.zmin, grid->zmin_q().data(), 4, *grid, window);
    return g;
  }

  // Brings the accumulators of `window` back to the host grid (queued: the caller's next
  // blocking call completes it).
  void ReturnAccumulators(const GridBuffers& g, Grid* grid, const internal::GridWindow& window) {
    const size_t cells = static_cast<size_t>(grid->cells());
    if (unified_) {
      Sync(g.count, cells * 4);
      Sync(g.weight_q, cells * 8);
      Sync(g.zmax, cells * 4);
      Sync(g.zmin, cells * 4);
      return;
    }
    CopyWindow(false, g.count, grid->count().data(), 4, *grid, window);
    CopyWindow(false, g.weight_q, grid->weight_q().data(), 8, *grid, window);
    CopyWindow(false, g.zmax, grid->zmax_q().data(), 4, *grid, window);
    CopyWindow(false, g.zmin, grid->zmin_q().data(), 4, *grid, window);
  }

  DeviceInfo info_;
  std::shared_ptr<DeviceContext> ctx_;
  bool unified_ = false;  // device memory is host memory: work on the host arrays in place
  cl::CommandQueue queue_;
  std::shared_ptr<KernelProfiler> profiler_ = std::make_shared<KernelProfiler>();
  DeviceKernel scatter_, weight_, rasterize_, finalize_, rotate_, score_, score_list_;
  bool tiled_ = false;  // score_ is gl_score_candidates_tiled
  PooledBuffer points_, rows_, border_, row_params_, image_, xyzw_, flags_;
  PooledBuffer raster_points_, dropped_, count_, weight_q_, zmax_, zmin_, value_;
  PooledBuffer match_points_, trig_, wq_, cells_, scores_, field_, list_;
  // The current candidate search: its parameters and the pyramid's levels on the device.
  GlScoreParams search_params_{};
  std::vector<cl::Buffer> levels_;
  std::vector<std::pair<int, int> > level_size_;  // width, height per level
  std::unique_ptr<OpenClSpectral> spectral_;
};

}  // namespace

bool BuiltWithOpenCl() { return true; }

std::vector<DeviceInfo> ListDevices(std::string* error) {
  std::vector<DeviceInfo> out;
  try {
    const std::vector<FoundDevice> found = Enumerate();
    const int pick = AutoPick(found);
    for (size_t i = 0; i < found.size(); ++i) {
      out.push_back(found[i].info);
      out.back().auto_pick = static_cast<int>(i) == pick;
    }
  } catch (const cl::Error& e) {
    if (error) *error = ToError(e, "listing OpenCL platforms").what();
  }
  return out;
}

namespace internal {

namespace {
FoundDevice SelectDevice(const std::string& device_spec) {
  std::vector<FoundDevice> found;
  try {
    found = Enumerate();
  } catch (const cl::Error& e) {
    throw Error(ErrorCode::kUnavailable, ToError(e, "no OpenCL platform").what(), e.err());
  }
  return found[Select(found, device_spec)];
}

// FNV-1a, to key ad-hoc sources in the program cache.
std::string HashOf(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return "fnv1a:" + std::to_string(h);
}
}  // namespace

void BuildOpenClSource(const std::string& device_spec, const std::string& source) {
  const FoundDevice d = SelectDevice(device_spec);
  try {
    DeviceContext::For(d.device)->Build("test source", source, HashOf(source));
  } catch (const cl::Error& e) {
    throw ToError(e, "building a program");
  }
}

int64_t OpenClProgramBuilds() { return g_program_builds.load(); }

OpenClBufferCounters OpenClBuffers() {
  return {g_pool_allocations.load(), g_pool_bytes.load(), g_host_wrappers.load()};
}

std::unique_ptr<Backend> MakeOpenClBackend(const std::string& device_spec) {
  const FoundDevice d = SelectDevice(device_spec);
  try {
    return std::make_unique<OpenClBackend>(d);
  } catch (const cl::Error& e) {
    throw ToError(e, "setting up OpenCL on " + d.info.name);
  }
}

}  // namespace internal

#endif  // GRIDLOC_HAVE_OPENCL

}  // namespace gridloc
