// The CPU backend: runs the CPU twins in fallback-cpu/ on host memory.
#include <omp.h>

#include "fallback-cpu/cpu_kernels.hpp"
#include "host/backend.hpp"
#include "host/spectral_prep.hpp"
#include "host/stopwatch.hpp"

namespace gridloc::internal {
namespace {

// The wall time of each CPU twin, summed per kernel name until Take (Backend::TakeKernelTimes).
class TwinTimes {
 public:
  template <typename F>
  void Run(const char* name, F&& twin) {
    const Clock::time_point t0 = Clock::now();
    twin();
    AddKernelTime(&totals_, name, 1, MsSince(t0));
  }

  std::vector<KernelTime> Take() {
    std::vector<KernelTime> out;
    out.swap(totals_);
    return out;
  }

 private:
  std::vector<KernelTime> totals_;
};

// GL_TWIN(times, fn, args...) runs cpu::fn(args...), timed under the name "fn".
#define GL_TWIN(times, fn, ...) (times).Run(#fn, [&] { cpu::fn(__VA_ARGS__); })

// At least n values in v: grown, never shrunk, so that a buffer shared by batches of different
// sizes (the shrunk window-placing pass, then the full-size one) is not zero-filled again on
// every call (4 % of a 512^2 phase correlation).
float* Reserve(std::vector<float>* v, size_t n) {
  if (v->size() < n) v->resize(n);
  return v->data();
}

// The first n values of v.
std::vector<float> Head(const std::vector<float>& v, size_t n) {
  return std::vector<float>(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(n));
}

// The spectral stages on host arrays: the CPU twins of kernels/spectral.cl, FFTW for the FFT.
class CpuSpectral final : public SpectralStages {
 public:
  explicit CpuSpectral(TwinTimes* times) : times_(times) {}

  void Correlate(const SpectralInput& in, SpectralOutput* out) override {
    const GlSpectralParams& p = in.params;
    const int sw = gl_surface_width(&p), sh = gl_surface_height(&p);
    const size_t n = 2 * static_cast<size_t>(gl_correlation_planes(&p)) * sw * sh;
    // A decimated surface's cross power reads only the band's columns of the spectra; the kept
    // stages are whole.
    const size_t spectrum = Forward(in, out->keep_stages, p.decimate && !out->keep_stages);
    float* cross = Reserve(&cross_, n);
    float* corr = Reserve(&corr_, n);
    GL_TWIN(*times_, gl_cross_power, p, spectrum_.data(), in.pairs.data(), in.lowpass_x.data(),
            in.lowpass_y.data(), cross);
    // A lone last pair's Hermitian plane by the real DFT (timed as the FFT stage it stands for).
    if (p.num_pairs % 2)
      times_->Run("gl_fft_2d", [&] {
        cpu::gl_fft_2d_real(sw, sh, gl_correlation_planes(&p), p.band_x, p.scale, cross, corr);
      });
    else
      GL_TWIN(*times_, gl_fft_2d, sw, sh, gl_correlation_planes(&p), +1, p.scale, cross, corr);
    if (out->keep_stages) {
      out->packed = packed_;
      out->spectrum = Head(spectrum_, spectrum);
      out->cross_power = Head(cross_, n);
      out->correlation = Head(corr_, n);
    }
  }

  void PeakRows(const SpectralInput& in, std::vector<float>* stats,
                std::vector<int32_t>* arg) override {
    const size_t rows = static_cast<size_t>(in.params.num_pairs) * gl_surface_height(&in.params);
    stats->resize(3 * rows);
    arg->resize(rows);
    GL_TWIN(*times_, gl_peak_rows, in.params, corr_.data(), stats->data(), arg->data());
  }

  void GatherPeaks(const SpectralInput& in, const std::vector<int32_t>& peaks, int radius,
                   std::vector<float>* window) override {
    window->resize(static_cast<size_t>(in.params.num_pairs) * (2 * radius + 1) * (2 * radius + 1));
    GL_TWIN(*times_, gl_gather_peak, in.params, corr_.data(), peaks.data(), radius, window->data());
  }

  void Upsample(const GlUpsampleParams& p, const std::vector<float>& kx,
                const std::vector<float>& ky, std::vector<float>* samples) override {
    float* t = Reserve(&t_, 2 * static_cast<size_t>(p.num_pairs) * p.count_y * p.samples);
    samples->resize(static_cast<size_t>(p.num_pairs) * p.samples * p.samples);
    GL_TWIN(*times_, gl_dft_upsample_rows, p, cross_.data(), kx.data(), t);
    GL_TWIN(*times_, gl_dft_upsample_cols, p, t, ky.data(), samples->data());
  }

  void Polar(const SpectralInput& in, const PolarRequest& r, PolarOutput* out) {
    const GlSpectralParams& p = in.params;
    const size_t plane = static_cast<size_t>(p.width) * p.height;
    Forward(in, false, false);
    const size_t mags = 2 * p.num_pairs * plane;
    GL_TWIN(*times_, gl_magnitude_spectra, p, spectrum_.data(), in.pairs.data(), r.hx.data(),
            r.hy.data(), Reserve(&mag_, mags));
    out->polar.resize(static_cast<size_t>(r.params.images) * r.params.angles * r.params.radii);
    GL_TWIN(*times_, gl_polar_resample, r.params, mag_.data(), r.trig.data(), out->polar.data());
    if (out->keep_stages) out->magnitude = Head(mag_, mags);
  }

 private:
  // gl_spectral_pack and the forward FFT into spectrum_, in place (the planes are larger than the
  // caches: one array instead of two is 0.7 ms less per 512 x 512 plane), of the band's columns
  // only with band_columns (gl_fft_2d_band); the packed planes are kept in packed_ only when
  // asked for. Returns the spectra's length (floats).
  size_t Forward(const SpectralInput& in, bool keep_packed, bool band_columns) {
    const GlSpectralParams& p = in.params;
    const size_t n = 2 * static_cast<size_t>(gl_spectrum_planes(&p)) * p.width * p.height;
    GL_TWIN(*times_, gl_spectral_pack, p, in.references, in.moving, in.slot_wx.data(),
            in.slot_wy.data(), in.slots.data(), in.slot_f.data(), Reserve(&spectrum_, n));
    if (keep_packed) packed_ = Head(spectrum_, n);
    if (band_columns)  // timed as the FFT stage it stands for
      times_->Run("gl_fft_2d", [&] {
        cpu::gl_fft_2d_band(p.width, p.height, gl_spectrum_planes(&p), -1, p.band_x,
                            spectrum_.data());
      });
    else
      GL_TWIN(*times_, gl_fft_2d, p.width, p.height, gl_spectrum_planes(&p), -1, 1.0f,
              spectrum_.data(), spectrum_.data());
    return n;
  }

  TwinTimes* times_;
  std::vector<float> packed_, spectrum_, cross_, corr_, t_, mag_;
};

class CpuBackend final : public Backend {
 public:
  std::string kind() const override { return "cpu"; }
  std::string device_type() const override { return "host"; }
  std::vector<KernelTime> TakeKernelTimes() override { return times_.Take(); }
  std::string name() const override {
    return "cpu: C++ fallback, " + std::to_string(omp_get_max_threads()) + " OpenMP threads";
  }

  void WeightPoints(const PreparedScan& in, DenseWeights* out) override {
    const size_t cells = static_cast<size_t>(in.params.num_rows) * in.params.azimuth_bins;
    out->image.assign(cells, GL_EMPTY_KEY);
    out->xyzw.resize(4 * cells);
    out->flags.resize(cells);
    GL_TWIN(times_, gl_range_image_scatter, in.params, in.points.data(), in.rows.data(),
            in.border_xy.data(), out->image.data());
    GL_TWIN(times_, gl_weight_points, in.params, in.points.data(), out->image.data(),
            in.row_params.data(), out->xyzw.data(), out->flags.data());
  }

  int64_t RasterizePoints(const GlRasterParams& params, const float* points4, const GridWindow&,
                          Grid* grid) override {
    int32_t dropped = 0;
    GL_TWIN(times_, gl_rasterize_points, params, points4, grid->count().data(),
            grid->weight_q().data(), grid->zmax_q().data(), grid->zmin_q().data(), &dropped);
    return dropped;
  }

  void FinalizeGrid(const GlFinalizeParams& params, Grid* grid) override {
    GL_TWIN(times_, gl_finalize_grid, params, grid->count().data(), grid->weight_q().data(),
            grid->zmax_q().data(), grid->zmin_q().data(), grid->value().data());
  }

  void ScoreCandidates(const PreparedMatch& in, const LikelihoodField& field,
                       CandidateScores* out) override {
    const GlScoreParams& p = in.params;
    out->cells.resize(2 * static_cast<size_t>(p.num_angles) * p.num_points);
    out->scores.resize(static_cast<size_t>(p.num_candidates));
    GL_TWIN(times_, gl_rotate_points, p, in.points4.data(), in.trig.data(), out->cells.data());
    GL_TWIN(times_, gl_score_candidates, p, out->cells.data(), in.wq.data(), field.value.data(),
            out->scores.data());
  }

  void BeginCandidateSearch(const PreparedMatch& in, const LikelihoodPyramid& pyramid) override {
    search_params_ = in.params;
    search_wq_ = in.wq;
    search_cells_.resize(2 * static_cast<size_t>(in.params.num_angles) * in.params.num_points);
    GL_TWIN(times_, gl_rotate_points, in.params, in.points4.data(), in.trig.data(),
            search_cells_.data());
    pyramid_ = &pyramid;
  }

  void ScoreCandidateList(int level, const std::vector<int32_t>& list,
                          std::vector<int64_t>* scores) override {
    const LikelihoodLevel& lv = pyramid_->levels.at(level);
    GlScoreParams p = search_params_;
    p.width = lv.width;
    p.height = lv.height;
    p.num_candidates = static_cast<int32_t>(list.size() / 4);
    scores->resize(static_cast<size_t>(p.num_candidates));
    GL_TWIN(times_, gl_score_candidate_list, p, search_cells_.data(), search_wq_.data(),
            lv.value.data(), list.data(), scores->data());
  }

  void PhaseCorrelate(const SpectralInput& in, SpectralOutput* out) override {
    RunPhaseCorrelation(&spectral_, in, out);
  }

  void PolarSpectra(const SpectralInput& in, const PolarRequest& request,
                    PolarOutput* out) override {
    spectral_.Polar(in, request, out);
  }

 private:
  GlScoreParams search_params_{};
  std::vector<int32_t> search_wq_, search_cells_;
  const LikelihoodPyramid* pyramid_ = nullptr;
  TwinTimes times_;
  CpuSpectral spectral_{&times_};
};

}  // namespace

#undef GL_TWIN

std::unique_ptr<Backend> MakeCpuBackend() { return std::make_unique<CpuBackend>(); }

}  // namespace gridloc::internal
