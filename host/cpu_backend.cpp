// The CPU backend: runs the CPU twins in fallback-cpu/ on host memory.
#include <omp.h>

#include "fallback-cpu/cpu_kernels.hpp"
#include "host/backend.hpp"

namespace gridloc::internal {
namespace {

class CpuBackend final : public Backend {
 public:
  std::string kind() const override { return "cpu"; }
  std::string name() const override {
    return "cpu: C++ fallback, " + std::to_string(omp_get_max_threads()) + " OpenMP threads";
  }

  void WeightPoints(const PreparedScan& in, DenseWeights* out) override {
    const size_t cells = static_cast<size_t>(in.params.num_rows) * in.params.azimuth_bins;
    out->image.assign(cells, GL_EMPTY_KEY);
    out->xyzw.resize(4 * cells);
    out->flags.resize(cells);
    cpu::gl_range_image_scatter(in.params, in.points.data(), in.rows.data(), in.border_xy.data(),
                                out->image.data());
    cpu::gl_weight_points(in.params, in.points.data(), out->image.data(), in.row_params.data(),
                          out->xyzw.data(), out->flags.data());
  }

  int64_t RasterizePoints(const GlRasterParams& params, const float* points4, const GridWindow&,
                          Grid* grid) override {
    int32_t dropped = 0;
    cpu::gl_rasterize_points(params, points4, grid->count().data(), grid->weight_q().data(),
                             grid->zmax_q().data(), grid->zmin_q().data(), &dropped);
    return dropped;
  }

  void FinalizeGrid(const GlFinalizeParams& params, Grid* grid) override {
    cpu::gl_finalize_grid(params, grid->count().data(), grid->weight_q().data(),
                          grid->zmax_q().data(), grid->zmin_q().data(), grid->value().data());
  }

  void ScoreCandidates(const PreparedMatch& in, const LikelihoodField& field,
                       CandidateScores* out) override {
    const GlScoreParams& p = in.params;
    out->cells.resize(2 * static_cast<size_t>(p.num_angles) * p.num_points);
    out->scores.resize(static_cast<size_t>(p.num_candidates));
    cpu::gl_rotate_points(p, in.points4.data(), in.trig.data(), out->cells.data());
    cpu::gl_score_candidates(p, out->cells.data(), in.wq.data(), field.value.data(),
                             out->scores.data());
  }

  void BeginCandidateSearch(const PreparedMatch& in, const LikelihoodPyramid& pyramid) override {
    search_params_ = in.params;
    search_wq_ = in.wq;
    search_cells_.resize(2 * static_cast<size_t>(in.params.num_angles) * in.params.num_points);
    cpu::gl_rotate_points(in.params, in.points4.data(), in.trig.data(), search_cells_.data());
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
    cpu::gl_score_candidate_list(p, search_cells_.data(), search_wq_.data(), lv.value.data(),
                                 list.data(), scores->data());
  }

 private:
  GlScoreParams search_params_{};
  std::vector<int32_t> search_wq_, search_cells_;
  const LikelihoodPyramid* pyramid_ = nullptr;
};

}  // namespace

std::unique_ptr<Backend> MakeCpuBackend() { return std::make_unique<CpuBackend>(); }

}  // namespace gridloc::internal
