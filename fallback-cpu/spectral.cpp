// CPU twin of kernels/spectral.cl (Rohde §III-B phase correlation, Guizar-Sicairos upsampled
// DFT, Reddy & Chatterji polar spectra): the same per-item helpers from common/spectral.h over
// OpenMP, and FFTW's 1D DFTs over blocks of rows and of columns (one plane per OpenMP thread, a
// plane left over on all of them) in place of the device's FFT passes.
#include <fftw3.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <mutex>
#include <new>
#include <stdexcept>
#include <string>
#include <system_error>
#include <tuple>
#include <vector>

#include "fallback-cpu/cpu_kernels.hpp"

namespace gridloc::cpu {
namespace {

// Below this much work (items, or multiply-adds for the upsampled DFT) a loop runs on the
// calling thread: a parallel region's barrier costs more than the work, and a lot more on a
// loaded machine.
constexpr int64_t kParallelMin = int64_t{1} << 15;
// The loops here (and the spectral host passes') are scheduled `guided`. A thread that starts
// late or runs slow (its vCPU shared or descheduled) takes only the smaller chunks that are left,
// instead of an equal share that all the others wait for. The iterations are independent, so
// the values are the same. One 512^2 call on the 2-core VM, static and guided alternated in one
// process (six runs of 20 rounds): guided took 0.85-1.03 of static's time, 0.93 in the median.

}  // namespace

namespace {

// Row y of an image rotated (gl_rotated_sample's values), into out, without gathers: the sample
// positions and their corners first (into the scratch rows), then runs of pixels whose bilinear
// corner is (x + offset, y0) for one offset and y0 (all of a row for small rotations, 115 px at
// 0.5 deg), loaded from two image rows as they lie; the rest (outside, or on the last column or
// row) through gl_bilinear. 3x faster than the gathers per pixel on the AVX-512 VM.
struct RotatedScratch {
  float *sx, *sy;  // sample position per pixel
  int32_t* run;    // 1 where the pixel continues the previous pixel's run
};

void RotatedRow(const float* __restrict img, int width, int height, float c, float sn, int y,
                const RotatedScratch& t, float* __restrict out) {
  float* __restrict sx = t.sx;
  float* __restrict sy = t.sy;
  int32_t* __restrict run = t.run;
  for (int x = 0; x < width; ++x) gl_rotated_position(width, height, c, sn, x, y, sx + x, sy + x);
  const float last_x = static_cast<float>(width - 1), last_y = static_cast<float>(height - 1);
  // Interior corners (not outside, not on the last column or row) that advance one column from
  // the previous pixel's in the same row.
  run[0] = 0;
  for (int x = 1; x < width; ++x) {
    const float fx = GL_FLOORF(sx[x]), fy = GL_FLOORF(sy[x]);
    run[x] = (fx >= 0.0f) & (fx < last_x) & (fy >= 0.0f) & (fy < last_y) &
             (fy == GL_FLOORF(sy[x - 1])) & (fx == GL_FLOORF(sx[x - 1]) + 1.0f);
  }
  int x = 0;
  while (x < width) {
    const float fx0 = GL_FLOORF(sx[x]), fy0 = GL_FLOORF(sy[x]);
    if (!(fx0 >= 0.0f && fx0 < last_x && fy0 >= 0.0f && fy0 < last_y)) {
      out[x] = gl_bilinear(img, width, height, sx[x], sy[x]);
      ++x;
      continue;
    }
    int end = x + 1;
    while (end < width && run[end]) ++end;
    const float* r0 = img + static_cast<size_t>(fy0) * width + static_cast<int>(fx0);
    const float* r1 = r0 + width;
#pragma GCC ivdep
    for (int k = 0; k < end - x; ++k)
      out[x + k] = gl_bilinear_blend(r0[k], r0[k + 1], r1[k], r1[k + 1],
                                     sx[x + k] - (fx0 + static_cast<float>(k)), sy[x + k] - fy0);
    x = end;
  }
}

// Row y of slot s into `out` (width floats): gl_slot_value per pixel, the slot's choices made
// outside the loops, which vectorize.
void SlotRow(const GlSpectralParams& p, const float* refs, const float* movs, const float* wx,
             const float* wy, const int32_t* slots, const float* slot_f, int s, int y,
             const RotatedScratch& t, float* __restrict out) {
  const int width = p.width, height = p.height;
  const size_t plane = static_cast<size_t>(width) * height;
  const float* img = (slots[4 * s] == GL_SLOT_REFERENCE ? refs : movs) + slots[4 * s + 1] * plane;
  const float* wxs = wx + static_cast<size_t>(s) * width;
  const float wys = wy[static_cast<size_t>(s) * height + y];
  const float* v = img + static_cast<size_t>(y) * width;
  if (slots[4 * s + 2]) {
    RotatedRow(img, width, height, slot_f[2 * s], slot_f[2 * s + 1], y, t, out);
    v = out;
  }
  for (int x = 0; x < width; ++x) out[x] = (wxs[x] * wys) * v[x];
}

}  // namespace

// Row by row (gl_pack_pixel's values: each plane row holds slots 2j and 2j + 1): each slot's row
// on its own, then both interleaved (a strided store in the slots' loops does not vectorize).
void gl_spectral_pack(const GlSpectralParams& p, const float* refs, const float* movs,
                      const float* wx, const float* wy, const int32_t* slots, const float* slot_f,
                      float* z) {
  const int64_t rows = static_cast<int64_t>(gl_spectrum_planes(&p)) * p.height;
  const size_t w = static_cast<size_t>(p.width);
#pragma omp parallel if (rows * p.width >= kParallelMin)
  {
    std::vector<float> scratch(4 * w);
    std::vector<int32_t> run(w);
    const RotatedScratch t{scratch.data() + 2 * w, scratch.data() + 3 * w, run.data()};
    float* __restrict a = scratch.data();
    float* __restrict b = scratch.data() + w;
#pragma omp for schedule(guided)
    for (int64_t r = 0; r < rows; ++r) {
      const int j = static_cast<int>(r >> p.log2_height);
      const int y = static_cast<int>(r & (p.height - 1));
      float* __restrict row = z + (2 * r << p.log2_width);
      SlotRow(p, refs, movs, wx, wy, slots, slot_f, 2 * j, y, t, a);
      if (2 * j + 1 < p.num_slots)
        SlotRow(p, refs, movs, wx, wy, slots, slot_f, 2 * j + 1, y, t, b);
      else
        std::fill(b, b + w, 0.0f);
      for (size_t x = 0; x < w; ++x) {
        row[2 * x] = a[x];
        row[2 * x + 1] = b[x];
      }
    }
  }
}

namespace {

// The twin's FFTW plans: one per transform shape (size, count, strides, direction, in or out of
// place, the arrays' alignments), measured on first use and kept for the process. FFTW's wisdom
// persists in a file, so that a shape is measured once per machine: GRIDLOC_FFTW_WISDOM names it
// (empty: none); by default $XDG_CACHE_HOME/gridloc/fftwf.wisdom, else
// ~/.cache/gridloc/fftwf.wisdom. A file that cannot be read or written only costs the
// measurement. GRIDLOC_FFTW_RIGOR (estimate, measure: the default, patient, exhaustive) sets how
// hard FFTW searches (ColumnRigor: harder for long columns at the default): `patient` takes
// 0.3-2 s per pass shape; what it finds goes into the wisdom, which later plans at any lower
// rigor reuse (FFTW takes wisdom of equal or greater rigor).
class FftwPlans {
 public:
  static FftwPlans& Get() {
    static FftwPlans plans;
    return plans;
  }

  unsigned rigor() const { return rigor_; }

  // The rigor of a pass of n-point DFTs over blocks of adjacent columns: FFTW_PATIENT where the
  // rigor is the default FFTW_MEASURE and n >= kPatientColumnsMin. Only the patient planner
  // considers FFTW's codelets that loop over the block's columns inside each butterfly: a
  // 256 x 256 plane's column pass took 0.11-0.12 ms by them against 0.17 ms as MEASURE plans it
  // (512 x 512: 0.54-0.61 against 0.95 ms), for planning once per machine: 0.8 s at 256 points,
  // 1.7 s at 512, 3.8 s at 1024, 7.9 s at 2048. Below 256 points MEASURE's plans were as fast
  // (128: 0.029 ms both).
  unsigned ColumnRigor(int n) const {
    constexpr int kPatientColumnsMin = 256;
    return rigor_ == FFTW_MEASURE && n >= kPatientColumnsMin ? unsigned{FFTW_PATIENT} : rigor_;
  }

  // The plan of `howmany` 1D DFTs of n complex values `stride` apart, the transforms `dist`
  // apart, from `in` to `out` (in place where they are the same; sign -1 forward, +1 inverse) at
  // `rigor`, to be run with fftwf_execute_dft on arrays aligned like these.
  fftwf_plan PlanMany(int n, int howmany, int stride, int dist, int sign, const float* in,
                      const float* out, unsigned rigor) {
    const int align_in = fftwf_alignment_of(const_cast<float*>(in));
    const int align_out = fftwf_alignment_of(const_cast<float*>(out));
    std::lock_guard<std::mutex> lock(mutex_);
    const ManyKey key{n, howmany, stride, dist, sign, in == out, align_in, align_out, rigor};
    auto it = many_.find(key);
    if (it != many_.end()) return it->second;
    const fftwf_plan plan = Measure(
        2 * (static_cast<size_t>(howmany - 1) * dist + static_cast<size_t>(n - 1) * stride + 1),
        align_in, align_out, in == out, rigor,
        "gl_fft_2d: FFTW has no plan for " + std::to_string(howmany) + " DFTs of " +
            std::to_string(n),
        [&](fftwf_complex* a, fftwf_complex* b, unsigned flags) {
          const int dims[1] = {n};
          return fftwf_plan_many_dft(1, dims, howmany, a, nullptr, stride, dist, b, nullptr, stride,
                                     dist, sign < 0 ? FFTW_FORWARD : FFTW_BACKWARD, flags);
        });
    many_.emplace(key, plan);
    return plan;
  }

  // The plan of `howmany` 1D complex-to-real DFTs (inverse) of n values each from its n / 2 + 1
  // complex values, the inputs `in_dist` complex values apart and the outputs n floats apart,
  // out of place between arrays fftwf_alloc'd (so aligned alike), at the rigor. It overwrites its
  // input.
  fftwf_plan PlanManyC2r(int n, int howmany, int in_dist) {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto key = std::make_tuple(n, howmany, in_dist);
    auto it = c2r_.find(key);
    if (it != c2r_.end()) return it->second;
    const fftwf_plan plan =
        Measure(2 * static_cast<size_t>(in_dist) * howmany, 0, 0, false, rigor_,
                "gl_fft_2d_real: FFTW has no plan for " + std::to_string(howmany) + " DFTs of " +
                    std::to_string(n),
                [&](fftwf_complex* a, fftwf_complex* b, unsigned flags) {
                  const int dims[1] = {n};
                  return fftwf_plan_many_dft_c2r(1, dims, howmany, a, nullptr, 1, in_dist,
                                                 reinterpret_cast<float*>(b), nullptr, 1, n, flags);
                });
    c2r_.emplace(key, plan);
    return plan;
  }

 private:
  using ManyKey = std::tuple<int, int, int, int, int, bool, int, int, unsigned>;

  FftwPlans() : rigor_(RigorFromEnvironment()) {
    if (const char* env = std::getenv("GRIDLOC_FFTW_WISDOM")) {
      wisdom_ = env;
    } else {
      const char* xdg = std::getenv("XDG_CACHE_HOME");
      const char* home = std::getenv("HOME");
      std::string dir;
      if (xdg && *xdg)
        dir = std::string(xdg) + "/gridloc";
      else if (home && *home)
        dir = std::string(home) + "/.cache/gridloc";
      if (!dir.empty()) {
        std::error_code ignored;
        std::filesystem::create_directories(dir, ignored);
        wisdom_ = dir + "/fftwf.wisdom";
      }
    }
    if (!wisdom_.empty()) fftwf_import_wisdom_from_filename(wisdom_.c_str());
  }

  ~FftwPlans() {
    for (auto& [key, plan] : many_) fftwf_destroy_plan(plan);
    for (auto& [key, plan] : c2r_) fftwf_destroy_plan(plan);
  }

  // The planner flag GRIDLOC_FFTW_RIGOR names (unset or empty: FFTW_MEASURE). Throws
  // runtime_error on any other value.
  static unsigned RigorFromEnvironment() {
    const char* env = std::getenv("GRIDLOC_FFTW_RIGOR");
    const std::string v = env ? env : "";
    if (v.empty() || v == "measure") return FFTW_MEASURE;
    if (v == "estimate") return FFTW_ESTIMATE;
    if (v == "patient") return FFTW_PATIENT;
    if (v == "exhaustive") return FFTW_EXHAUSTIVE;
    throw std::runtime_error("GRIDLOC_FFTW_RIGOR is '" + v +
                             "': it takes estimate, measure, patient or exhaustive");
  }

  // make(a, b, flags) planned at `rigor` (measuring overwrites the arrays it plans on: scratch
  // ones of `floats` floats, aligned like the caller's; b is a when in place); the wisdom is
  // saved. Throws runtime_error(`failure`) without a plan. With mutex_ held.
  template <typename Make>
  fftwf_plan Measure(size_t floats, int align_in, int align_out, bool in_place, unsigned rigor,
                     const std::string& failure, Make&& make) {
    float* scratch = fftwf_alloc_real(2 * floats + 64);
    if (!scratch) throw std::bad_alloc();
    float* a = Aligned(scratch, align_in);
    float* b = in_place ? a : Aligned(a + floats + 16, align_out);
    // (Every float alignment is found within 4 floats; were one not, the plan must not rely on it.)
    const bool matched = fftwf_alignment_of(a) == align_in && fftwf_alignment_of(b) == align_out;
    const fftwf_plan plan =
        make(reinterpret_cast<fftwf_complex*>(a), reinterpret_cast<fftwf_complex*>(b),
             rigor | (matched ? 0u : FFTW_UNALIGNED));
    fftwf_free(scratch);
    if (!plan) throw std::runtime_error(failure);
    SaveWisdom();
    return plan;
  }

  // The first pointer from p on whose FFTW alignment is `alignment`.
  static float* Aligned(float* p, int alignment) {
    for (int k = 0; k < 32; ++k)
      if (fftwf_alignment_of(p + k) == alignment) return p + k;
    return p;
  }

  // Merges the file's wisdom (another process may have added to it) with this process's and
  // writes it back atomically (a rename).
  void SaveWisdom() const {
    if (wisdom_.empty()) return;
    fftwf_import_wisdom_from_filename(wisdom_.c_str());
    const std::string tmp = wisdom_ + "." + std::to_string(::getpid());
    if (fftwf_export_wisdom_to_filename(tmp.c_str()) && std::rename(tmp.c_str(), wisdom_.c_str()))
      std::remove(tmp.c_str());
  }

  std::mutex mutex_;
  const unsigned rigor_;  // the planner flag: FFTW_MEASURE unless GRIDLOC_FFTW_RIGOR says
  std::map<ManyKey, fftwf_plan> many_;
  std::map<std::tuple<int, int, int>, fftwf_plan> c2r_;
  std::string wisdom_;
};

// Planes at least this large run their blocks on all threads when they cannot each have one
// (512 x 512 on the 2-core VM).
constexpr int64_t kThreadedFftMin = int64_t{1} << 16;

// A plane's 2D DFT as FFTW's 1D DFTs over blocks: the rows, kFftBlock at a time, then the
// columns in place, kFftBlock adjacent ones at a time (FftwPlans::ColumnRigor). Every block of a
// pass, in every plane, runs one plan: the planes' and the blocks' offsets are multiples of 4
// floats (both sides are powers of two of at least 8), so they keep the first plane's alignment. A
// plane of at least kThreadedFftMin pixels that has no thread of its own runs its blocks on all
// threads. 256 x 256, one thread, alternated: 0.29 ms against 0.42 ms for FFTW's own 2D plan at
// MEASURE (0.30 ms at PATIENT, after 3 s of planning).
constexpr int kFftBlock = 32;

struct FftPasses {
  int width, height, row_block, column_block;
  fftwf_plan rows;     // row_block row DFTs from `in` to `out`
  fftwf_plan columns;  // column_block column DFTs in place in `out`
};

FftPasses PlanPasses(int width, int height, int sign, const float* in, const float* out) {
  FftwPlans& f = FftwPlans::Get();
  const int rb = std::min(kFftBlock, height), cb = std::min(kFftBlock, width);
  return {width,
          height,
          rb,
          cb,
          f.PlanMany(width, rb, 1, width, sign, in, out, f.rigor()),
          f.PlanMany(height, cb, width, 1, sign, out, out, f.ColumnRigor(height))};
}

// The blocks of columns that cover columns 0 .. band and width - band .. width - 1 (band < 0: every
// column), in order.
std::vector<int> ColumnBlocks(int width, int column_block, int band) {
  const int blocks = width / column_block;
  std::vector<int> out;
  for (int b = 0; b < blocks; ++b) {
    const int x0 = b * column_block, x1 = x0 + column_block - 1;
    if (band < 0 || x0 <= band || x1 >= width - band) out.push_back(b);
  }
  return out;
}

fftwf_complex* AsComplex(const float* v) {
  return reinterpret_cast<fftwf_complex*>(const_cast<float*>(v));
}

// The passes over one plane: its rows from in into out, then `column_blocks` of out, each block
// times `scale` while it is in the cache (on all threads where `parallel`).
void RunPasses(const FftPasses& p, const std::vector<int>& column_blocks, float scale,
               bool parallel, const float* in, float* out) {
  const int row_blocks = p.height / p.row_block;
  const int blocks = static_cast<int>(column_blocks.size());
  const size_t row_step = 2 * static_cast<size_t>(p.row_block) * p.width;
  const size_t stride = 2 * static_cast<size_t>(p.width);
#pragma omp parallel if (parallel)
  {
#pragma omp for schedule(guided)
    for (int b = 0; b < row_blocks; ++b)
      fftwf_execute_dft(p.rows, AsComplex(in + row_step * b), AsComplex(out + row_step * b));
#pragma omp for schedule(guided)
    for (int i = 0; i < blocks; ++i) {
      float* z = out + 2 * static_cast<size_t>(column_blocks[i]) * p.column_block;
      fftwf_execute_dft(p.columns, AsComplex(z), AsComplex(z));
      if (scale != 1.0f)
        for (int y = 0; y < p.height; ++y)
          for (int x = 0; x < 2 * p.column_block; ++x) z[stride * y + x] *= scale;
    }
  }
}

// The 2D DFTs of `images` planes (those columns of each only, ColumnBlocks) from in into out,
// times `scale`: one plane per thread, as many rounds of them as fill every thread; the planes
// left over (fewer than the threads) one after another, each on all threads, where they are
// large enough.
void Fft2d(int width, int height, int images, int sign, int band, float scale, const float* in,
           float* out) {
  const size_t plane = 2 * static_cast<size_t>(width) * height;
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  const bool large = int64_t{width} * height >= kThreadedFftMin;
  const int shared = threads > 1 && large ? images % threads : 0;
  const int own = images - shared;
  const FftPasses passes = PlanPasses(width, height, sign, in, out);
  const std::vector<int> blocks = ColumnBlocks(width, passes.column_block, band);
#pragma omp parallel for schedule(guided) if (own > 1)
  for (int m = 0; m < own; ++m)
    RunPasses(passes, blocks, scale, false, in + plane * m, out + plane * m);
  for (int m = own; m < images; ++m)
    RunPasses(passes, blocks, scale, shared > 0, in + plane * m, out + plane * m);
}

// Floats of this thread kept between calls, aligned for FFTW.
class FftwBuffer {
 public:
  ~FftwBuffer() { fftwf_free(p_); }
  float* Get(size_t need) {
    if (n_ < need) {
      fftwf_free(p_);
      p_ = fftwf_alloc_real(need);
      if (!p_) throw std::bad_alloc();
      n_ = need;
    }
    return p_;
  }

 private:
  float* p_ = nullptr;
  size_t n_ = 0;
};

}  // namespace

unsigned gl_fftw_rigor() { return FftwPlans::Get().rigor(); }

void gl_fft_2d(int width, int height, int images, int sign, float scale, const float* in,
               float* out) {
  // Out of place, a complex DFT preserves its input (FFTW_PRESERVE_INPUT is the default).
  Fft2d(width, height, images, sign, -1, scale, in, out);
}

void gl_fft_2d_real(int width, int height, int images, int band, float scale, const float* in,
                    float* out) {
  if (int64_t{width} * height < kRealDftMinPixels) {
    gl_fft_2d(width, height, images, +1, scale, in, out);
    return;
  }
  const size_t plane = 2 * static_cast<size_t>(width) * height;
  if (images > 1) gl_fft_2d(width, height, images - 1, +1, scale, in, out);
  // The last plane's columns 0 .. width / 2 that can be non-zero (0 .. band; whole blocks of
  // them) by the complex DFT, zeros in the others up to width / 2, then its rows by the
  // complex-to-real one, in buffers of this thread (the DFTs overwrite them). (The columns out of
  // place, from the input into the buffer without the copy, took 0.45 against 0.33 ms at
  // 256 x 256 on one thread.)
  static thread_local FftwBuffer spectrum_buffer, real_buffer;
  float* h = spectrum_buffer.Get(plane);
  float* r = real_buffer.Get(plane / 2);
  FftwPlans& f = FftwPlans::Get();
  const int cb = std::min(kFftBlock, width), rb = std::min(kFftBlock, height);
  // The columns that can be non-zero, and the blocks' columns that hold them.
  const int nonzero = band >= 0 && band < width / 2 ? band + 1 : width / 2 + 1;
  const int kept = std::min(width, (nonzero + cb - 1) / cb * cb);
  const fftwf_plan columns = f.PlanMany(height, cb, width, 1, +1, h, h, f.ColumnRigor(height));
  const fftwf_plan rows = f.PlanManyC2r(width, rb, width);
  const float* src = in + plane * (images - 1);
  float* dst = out + plane * (images - 1);
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  const bool parallel = threads > 1 && int64_t{width} * height >= kThreadedFftMin;
#pragma omp parallel if (parallel)
  {
#pragma omp for schedule(guided)
    for (int y = 0; y < height; ++y) {
      float* row = h + 2 * static_cast<size_t>(y) * width;
      std::copy(src + 2 * static_cast<size_t>(y) * width,
                src + 2 * static_cast<size_t>(y) * width + 2 * kept, row);
      std::fill(row + 2 * kept, row + 2 * std::max(kept, width / 2 + 1), 0.0f);
    }
#pragma omp for schedule(guided)
    for (int b = 0; b < kept / cb; ++b) {
      float* z = h + 2 * static_cast<size_t>(b) * cb;
      fftwf_execute_dft(columns, AsComplex(z), AsComplex(z));
    }
#pragma omp for schedule(guided)
    for (int b = 0; b < height / rb; ++b) {
      const size_t i0 = static_cast<size_t>(b) * rb * width;
      fftwf_execute_dft_c2r(rows, AsComplex(h + 2 * i0), r + i0);
      // (the block's values into place while they are in the cache)
      for (size_t i = i0; i < i0 + static_cast<size_t>(rb) * width; ++i) {
        dst[2 * i] = scale * r[i];
        dst[2 * i + 1] = 0.0f;
      }
    }
  }
}

void gl_fft_2d_band(int width, int height, int images, int sign, int band, float* z) {
  Fft2d(width, height, images, sign, band, 1.0f, z, z);
}

namespace {

// out[i] = src[-i] (or its conjugate) for the count complex values i = 0 .. count - 1 (src
// points at the one that goes first): four at a time by a vector shuffle (the loop with a
// negative stride stayed scalar: a fifth of the cross power's time).
template <bool kConjugate>
void ReversedComplex(const float* src, int count, float* __restrict out) {
  typedef float Four __attribute__((vector_size(32)));  // 4 complex values
  typedef int32_t FourIndex __attribute__((vector_size(32)));
  [[maybe_unused]] const FourIndex reverse = {6, 7, 4, 5, 2, 3, 0, 1};
  const Four sign = {1.0f, kConjugate ? -1.0f : 1.0f, 1.0f, kConjugate ? -1.0f : 1.0f,
                     1.0f, kConjugate ? -1.0f : 1.0f, 1.0f, kConjugate ? -1.0f : 1.0f};
  int i = 0;
  for (; i + 4 <= count; i += 4) {
    Four v;
    std::memcpy(&v, src - 2 * (i + 3), sizeof v);  // src[-i - 3] .. src[-i]
#if defined(__clang__)
    const Four r = __builtin_shufflevector(v, v, 6, 7, 4, 5, 2, 3, 0, 1) * sign;
#else
    const Four r = __builtin_shuffle(v, reverse) * sign;
#endif
    std::memcpy(out + 2 * i, &r, sizeof r);
  }
  for (; i < count; ++i) {
    out[2 * i] = src[-2 * i];
    out[2 * i + 1] = kConjugate ? -src[-2 * i + 1] : src[-2 * i + 1];
  }
}

// Z(-kx, -ky) for kx = 0 .. count - 1 (count <= width) from row -ky (`mirror`) of a packed plane
// width wide: the bins that pair with row ky's, in its order, so that the cross-power loop reads
// both forwards.
void MirroredRow(const float* mirror, int width, int count, float* out) {
  out[0] = mirror[0];
  out[1] = mirror[1];
  ReversedComplex<false>(mirror + 2 * (width - 1), count - 1, out + 2);
}

// One pair's operands along a row ky of frequencies kx = 0 .. count - 1: for the reference (c)
// and the moving image (d), the parts of row ky of its packed plane and of the mirrored row -ky
// (MirroredRow, in `buffer`) that gl_unpack_parts takes, and the pair's guards. `shared`: both
// slots lie in one plane (a single call's pair), so that d's parts are c's swapped.
struct PairRow {
  const float *c_re_k, *c_re_m, *c_im_k, *c_im_m, *d_re_k, *d_re_m, *d_im_k, *d_im_m;
  float c_sign, d_sign, epsilon;
  bool shared;
};

PairRow MakePairRow(const GlSpectralParams& p, const float* z, const int32_t* pairs, int b, int ky,
                    int count, float* buffer) {
  const size_t plane = static_cast<size_t>(p.width) * p.height;
  const int my = ky == 0 ? 0 : p.height - ky;
  const auto row = [&](int32_t s, int y) {
    return z + 2 * ((s >> 1) * plane + static_cast<size_t>(y) * p.width);
  };
  const int32_t c = pairs[2 * b], d = pairs[2 * b + 1];
  const int co = c & 1, od = d & 1;
  const float *ck = row(c, ky), *cm = buffer, *dk = row(d, ky), *dm = buffer;
  MirroredRow(row(c, my), p.width, count, buffer);
  if (c >> 1 != d >> 1) {  // (else both slots' mirrored row is the same)
    MirroredRow(row(d, my), p.width, count, buffer + 2 * p.width);
    dm = buffer + 2 * p.width;
  }
  return {ck + co,           cm + co,           ck + 1 - co, cm + 1 - co,
          dk + od,           dm + od,           dk + 1 - od, dm + 1 - od,
          co ? -0.5f : 0.5f, od ? -0.5f : 0.5f, p.epsilon,   c >> 1 == d >> 1 && c != d};
}

// gl_pair_cross_power at (kx, ky) from the pair's rows. kShared (r.shared): d's parts read as
// c's swapped, the same values from four streams instead of eight (which the compiler cannot
// tell apart: a 256 x 256 plane in 0.117 against 0.157 ms on one thread).
template <int kSpomf, bool kShared>
inline void PairCrossPower(const PairRow& r, int kx, float wl, float* q) {
  const int i = 2 * kx;
  float c[2], d[2];
  gl_unpack_parts(r.c_re_k[i], r.c_re_m[i], r.c_im_k[i], r.c_im_m[i], r.c_sign, c);
  if (kShared)
    gl_unpack_parts(r.c_im_k[i], r.c_im_m[i], r.c_re_k[i], r.c_re_m[i], r.d_sign, d);
  else
    gl_unpack_parts(r.d_re_k[i], r.d_re_m[i], r.d_im_k[i], r.d_im_m[i], r.d_sign, d);
  gl_cross_power_bins(c, d, r.epsilon, kSpomf, wl, q);
}

// Bins k0 .. k0 + count - 1 of row ky of a plane of gl_cross_power, into q from bin k0 on: the
// kernel's helpers per frequency, in a loop the compiler vectorizes (every choice made outside).
// The plane's first pair writes Q_2j (kSecond false), its second adds i Q_2j+1
// (gl_cross_power_at's sums, in its order): one pair per loop, as a loop over both pairs' 16
// operand streams vectorized 3x worse.
template <int kSpomf, bool kSecond, bool kShared>
void CrossPowerRow(const PairRow r, const int k0, const int count, const float ly, const float* lx,
                   float* __restrict q) {
  for (int i = 0; i < count; ++i) {
    const int kx = k0 + i;
    float v[2];
    PairCrossPower<kSpomf, kShared>(r, kx, lx[kx] * ly, v);
    if (kSecond) {
      q[2 * i] -= v[1];
      q[2 * i + 1] += v[0];
    } else {
      q[2 * i] = v[0];
      q[2 * i + 1] = v[1];
    }
  }
}

template <int kSpomf>
void CrossPowerRow(const PairRow& a, const PairRow* b, int k0, int count, float ly, const float* lx,
                   float* q) {
  if (a.shared)
    CrossPowerRow<kSpomf, false, true>(a, k0, count, ly, lx, q);
  else
    CrossPowerRow<kSpomf, false, false>(a, k0, count, ly, lx, q);
  if (b) CrossPowerRow<kSpomf, true, false>(*b, k0, count, ly, lx, q);
}

}  // namespace

// Row by row of the surface planes: gl_cross_power_at's values, from its helpers, in loops the
// compiler vectorizes. Decimated, a row holds the band's bins 0 .. band_x and -band_x .. -1 of
// spectrum row ky (gl_surface_bin), zeros between them, and rows outside the band are zero.
// The last plane of an odd number of pairs holds one pair's Q, which is Hermitian to the bit (the
// unpacked spectra at -k are the conjugates of those at k, and the low-pass is even): its
// entries right of the middle column are the conjugates of their mirrors (x, y) -> (-x, -y)
// modulo the plane, filled in after the others, which is half the plane's work.
void gl_cross_power(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                    const float* lx, const float* ly, float* q) {
  const int width = gl_surface_width(&p), log2_h = p.log2_height - p.decimate;
  const int height = 1 << log2_h;
  const int planes = gl_correlation_planes(&p);
  const int64_t rows = static_cast<int64_t>(planes) << log2_h;
  const int spomf = p.mode == GL_SPOMF;
  // The runs of a row: spectrum bins k0 .. k0 + count - 1 at entry x0; the lone pair's plane
  // computes the first (up to the middle column) and mirrors the others' entries.
  struct Run {
    int k0, count, x0;
  };
  std::vector<Run> runs, lone_runs;
  if (p.decimate) {
    runs = {{0, p.band_x + 1, 0}, {p.width - p.band_x, p.band_x, width - p.band_x}};
    lone_runs = {runs[0]};
  } else {
    runs = {{0, p.width, 0}};
    lone_runs = {{0, p.width / 2 + 1, 0}};
  }
  const int64_t lone_rows = (p.num_pairs & 1) ? int64_t{height} : 0;
  const int64_t lone_begin = rows - lone_rows;
  const int mirrored_x0 = p.decimate ? width - p.band_x : p.width / 2 + 1;
#pragma omp parallel if (rows * width >= kParallelMin)
  {
    std::vector<float> mirrored(8 * static_cast<size_t>(p.width));
#pragma omp for schedule(guided)
    for (int64_t r = 0; r < rows; ++r) {
      const int j = static_cast<int>(r >> log2_h);
      const int ky =
          gl_surface_bin(static_cast<int>(r & (height - 1)), p.height, p.decimate, p.band_y);
      float* row = q + 2 * r * width;
      if (p.decimate) std::fill(row, row + 2 * width, 0.0f);
      if (ky < 0) continue;
      const std::vector<Run>& row_runs = r >= lone_begin ? lone_runs : runs;
      const int count =
          row_runs.back().k0 + row_runs.back().count;  // the bins read: 0 .. count - 1
      const PairRow a = MakePairRow(p, z, pairs, 2 * j, ky, count, mirrored.data());
      PairRow b{};
      const bool two = 2 * j + 1 < p.num_pairs;
      if (two) b = MakePairRow(p, z, pairs, 2 * j + 1, ky, count, mirrored.data() + 4 * p.width);
      for (const Run& run : row_runs) {
        float* out = row + 2 * run.x0;
        if (spomf)
          CrossPowerRow<1>(a, two ? &b : nullptr, run.k0, run.count, ly[ky], lx, out);
        else
          CrossPowerRow<0>(a, two ? &b : nullptr, run.k0, run.count, ly[ky], lx, out);
      }
    }
    // (the loop's barrier: every mirror is written)
#pragma omp for schedule(guided)
    for (int64_t i = 0; i < lone_rows; ++i) {
      const int y = static_cast<int>(i);
      if (gl_surface_bin(y, p.height, p.decimate, p.band_y) < 0) continue;
      float* row = q + 2 * (lone_begin + y) * width;  // (rows 0 and height / 2 are their mirrors)
      const float* mirror = q + 2 * (lone_begin + ((height - y) & (height - 1))) * width;
      ReversedComplex<true>(mirror + 2 * (width - mirrored_x0), width - mirrored_x0,
                            row + 2 * mirrored_x0);
    }
  }
}

namespace {

// gl_peak_row for the kPeakLanes rows r0 .. r0 + kPeakLanes - 1 at once, each row's sums in its
// order: the rows' chains of dependent additions run side by side as the lanes of one vector
// (one row's chains ran at a value per 4 cycles; 2.3x the time for a 256 x 256 surface).
constexpr int kPeakLanes = 8;

void PeakRowGroup(const GlSpectralParams& p, const float* corr, int r0, float* row_stats,
                  int32_t* row_arg) {
  const int log2_h = p.log2_height - p.decimate;
  const int w = gl_surface_width(&p);
  const float* row[kPeakLanes];
  for (int j = 0; j < kPeakLanes; ++j) {
    const int r = r0 + j, b = r >> log2_h;
    row[j] = gl_surface(&p, corr, b) + 2 * static_cast<size_t>(r - (b << log2_h)) * w;
  }
  // (GCC's vector types: the loop over the lanes as written stayed scalar, with branches)
  typedef float Lanes __attribute__((vector_size(4 * kPeakLanes)));
  typedef int32_t IntLanes __attribute__((vector_size(4 * kPeakLanes)));
  Lanes best, sum = {}, sum2 = {};
  IntLanes at = {};
  for (int j = 0; j < kPeakLanes; ++j) best[j] = row[j][0];
  for (int x = 0; x < w; ++x) {
    const int shift = (x <= w / 2 ? x : w - x) << p.decimate;
    const IntLanes allowed = IntLanes{} + (p.max_shift <= 0 || shift <= p.max_shift ? -1 : 0);
    Lanes v;
    for (int j = 0; j < kPeakLanes; ++j) v[j] = row[j][2 * x];
    const IntLanes better = (v > best) & allowed;
    best = better ? v : best;
    at = better ? IntLanes{} + x : at;
    sum += v;
    sum2 += v * v;
  }
  for (int j = 0; j < kPeakLanes; ++j) {
    const size_t r = static_cast<size_t>(r0 + j);
    row_stats[3 * r] = best[j];
    row_stats[3 * r + 1] = sum[j];
    row_stats[3 * r + 2] = sum2[j];
    row_arg[r] = at[j];
  }
}

}  // namespace

// Groups of kPeakLanes rows (PeakRowGroup), the rows left over one by one.
void gl_peak_rows(const GlSpectralParams& p, const float* corr, float* row_stats,
                  int32_t* row_arg) {
  const int rows = p.num_pairs * gl_surface_height(&p);
  const int groups = rows / kPeakLanes;
#pragma omp parallel if (int64_t{rows} * gl_surface_width(&p) >= kParallelMin)
  {
#pragma omp for schedule(guided) nowait
    for (int g = 0; g < groups; ++g) PeakRowGroup(p, corr, g * kPeakLanes, row_stats, row_arg);
#pragma omp for schedule(guided)
    for (int r = groups * kPeakLanes; r < rows; ++r) gl_peak_row(&p, corr, r, row_stats, row_arg);
  }
}

void gl_gather_peak(const GlSpectralParams& p, const float* corr, const int32_t* peaks,
                    int32_t radius, float* window) {
  const int total = p.num_pairs * (2 * radius + 1) * (2 * radius + 1);
  for (int g = 0; g < total; ++g) gl_gather_at(&p, corr, peaks, radius, g, window);
}

namespace {

// Every sample of pair b's band row lr of gl_dft_upsample_rows at once (gl_upsample_row_at's
// sums, term by term in its order): each Q(l, k) is read once and the loop over the samples,
// adjacent in kx, vectorizes. `e` holds kx's factors planar (PlanarFactors), so that the loop's
// vectors load them without shuffles. At most kMaxRowSamples samples.
constexpr int kMaxRowSamples = 32;

template <int kSamples>
void UpsampleRow(const GlUpsampleParams& p, const float* q, const float* planar, int b, int lr,
                 float* __restrict t) {
  const int samples = kSamples > 0 ? kSamples : p.samples;
  const int l = gl_band_bin(lr, p.band_y, p.count_y, p.plane_height);
  const float* row = q + 2 * ((static_cast<size_t>(b >> 1) * p.plane_height + l) * p.plane_width);
  const float* e = planar + 2 * static_cast<size_t>(b) * p.count_x * samples;
  // Sums sized to a fixed count stay in vector registers. The sample loop must stay a loop:
  // unrolled, it leaves the column loop innermost, which -O3 vectorizes as in-order reductions
  // (10-15x slower).
  constexpr int kSums = kSamples > 0 ? kSamples : kMaxRowSamples;
  float re[kSums] = {}, im[kSums] = {};
  for (int kr = 0; kr < p.count_x; ++kr) {
    const int k = gl_band_bin(kr, p.band_x, p.count_x, p.plane_width);
    const float a = row[2 * k], c = row[2 * k + 1];
    const float* __restrict er = e + 2 * static_cast<size_t>(kr) * samples;
    const float* __restrict ei = er + samples;
#pragma GCC unroll 1
    for (int s = 0; s < samples; ++s) {
      re[s] += a * er[s] - c * ei[s];
      im[s] += a * ei[s] + c * er[s];
    }
  }
  for (int s = 0; s < samples; ++s) {
    t[2 * s] = re[s];
    t[2 * s + 1] = im[s];
  }
}

// kx's factors (pair, column, sample: interleaved complex) planar: per pair and column the
// samples' real parts, then their imaginary parts.
std::vector<float> PlanarFactors(const GlUpsampleParams& p, const float* kx) {
  const size_t groups = static_cast<size_t>(p.num_pairs) * p.count_x;
  const int samples = p.samples;
  std::vector<float> planar(2 * groups * samples);
  for (size_t g = 0; g < groups; ++g) {
    const float* in = kx + 2 * g * samples;
    float* out = planar.data() + 2 * g * samples;
    for (int s = 0; s < samples; ++s) {
      out[s] = in[2 * s];
      out[samples + s] = in[2 * s + 1];
    }
  }
  return planar;
}

}  // namespace

// Row by row (UpsampleRow), or item by item for more than kMaxRowSamples samples.
void gl_dft_upsample_rows(const GlUpsampleParams& p, const float* q, const float* kx, float* t) {
  const int rows = p.num_pairs * p.count_y;
  const bool parallel = int64_t{rows} * p.samples * p.count_x >= kParallelMin;
  if (p.samples > kMaxRowSamples) {
    const int total = rows * p.samples;
#pragma omp parallel for schedule(guided) if (parallel)
    for (int g = 0; g < total; ++g) gl_upsample_row_at(&p, q, kx, g, t);
    return;
  }
  const std::vector<float> planar = PlanarFactors(p, kx);
  auto run = [&](auto row) {
#pragma omp parallel for schedule(guided) if (parallel)
    for (int br = 0; br < rows; ++br)
      row(p, q, planar.data(), br / p.count_y, br % p.count_y,
          t + 2 * static_cast<size_t>(br) * p.samples);
  };
  // The levels' sample counts fixed at compile time: the sample loop then becomes whole vectors
  // (4-5x faster than a run-time count on AVX-512).
  if (p.samples == GL_UPSAMPLE_FINE_SAMPLES)
    run(UpsampleRow<GL_UPSAMPLE_FINE_SAMPLES>);
  else if (p.samples == GL_UPSAMPLE_COARSE_SAMPLES)
    run(UpsampleRow<GL_UPSAMPLE_COARSE_SAMPLES>);
  else
    run(UpsampleRow<0>);
}

void gl_dft_upsample_cols(const GlUpsampleParams& p, const float* t, const float* ky, float* out) {
  const int total = p.num_pairs * p.samples * p.samples;
#pragma omp parallel for schedule(guided) if (int64_t{total} * p.count_y >= kParallelMin)
  for (int g = 0; g < total; ++g) gl_upsample_col_at(&p, t, ky, g, out);
}

void gl_magnitude_spectra(const GlSpectralParams& p, const float* z, const int32_t* pairs,
                          const float* hx, const float* hy, float* mag) {
  const int64_t total = static_cast<int64_t>(p.num_pairs) * p.width * p.height;
#pragma omp parallel for schedule(guided) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_magnitude_at(&p, z, pairs, hx, hy, g, mag);
}

void gl_polar_resample(const GlPolarParams& p, const float* mag, const float* trig, float* polar) {
  const int64_t total = static_cast<int64_t>(p.images) * p.angles * p.radii;
#pragma omp parallel for schedule(guided) if (total >= kParallelMin)
  for (int64_t g = 0; g < total; ++g) gl_polar_at(&p, mag, trig, g, polar);
}

}  // namespace gridloc::cpu
