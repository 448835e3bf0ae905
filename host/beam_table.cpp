// Beam elevation tables.
#include "gridloc/beam_table.hpp"

#include "gridloc/error.hpp"

namespace gridloc {

BeamTable BeamTable::Vlp16() {
  BeamTable t{"VLP-16", {}};
  for (int r = 0; r < 16; ++r) t.elevation_deg.push_back(-15.0f + 2.0f * r);
  return t;
}

BeamTable BeamTable::Hdl64e() {
  BeamTable t{"HDL-64E", {}};
  for (int r = 0; r < 32; ++r) t.elevation_deg.push_back(2.0f - r * (10.33f / 31.0f));
  for (int r = 0; r < 32; ++r) t.elevation_deg.push_back(-8.83f - r * 0.5f);
  return t;
}

BeamTable BeamTable::Planar() { return BeamTable{"planar", {0.0f}}; }

BeamTable BeamTable::ByName(const std::string& name) {
  if (name == "vlp16") return Vlp16();
  if (name == "hdl64e") return Hdl64e();
  if (name == "planar") return Planar();
  throw Error(ErrorCode::kInvalidArgument,
              "unknown beam table '" + name + "' (vlp16|hdl64e|planar)");
}

}  // namespace gridloc
