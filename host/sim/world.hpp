// Ray casting of the simulator's world: vertical prisms (oriented boxes), vertical cylinders and
// spheres over the ground plane z = 0, indexed in a uniform 2D grid, and a column caster that
// traces one firing azimuth for all beams of a LiDAR at once. World frame: x, y, z in metres.
#pragma once

#include <cstdint>
#include <vector>

namespace gridloc::sim {

enum class PrimKind : uint8_t { kBox, kCylinder, kSphere };

// What a primitive belongs to (for counts, reflectivity and tests).
enum class ObjectKind : uint8_t {
  kSidewalk,
  kBuilding,
  kTrunk,
  kCrown,
  kBush,
  kPole,
  kSign,
  kParkedCar,
  kMovingVehicle,
};

struct Prim {
  PrimKind kind = PrimKind::kBox;
  ObjectKind object = ObjectKind::kBuilding;
  float reflectivity = 0.3f;  // 0..1, the intensity of a head-on return
  double cx = 0.0, cy = 0.0;  // centre of the footprint (sphere: of the sphere)
  double c = 1.0, s = 0.0;    // box: cos and sin of the yaw of its length axis
  double hx = 0.0, hy = 0.0;  // box: half length and half width; cylinder, sphere: hx = radius
  double z0 = 0.0, z1 = 0.0;  // bottom and top (sphere: centre +- radius)

  // An oriented box of `length` along `yaw` (rad), `width` across, from z0 to z1.
  static Prim Box(double cx, double cy, double yaw, double length, double width, double z0,
                  double z1, ObjectKind object, float reflectivity);
  static Prim Cylinder(double cx, double cy, double radius, double z0, double z1, ObjectKind object,
                       float reflectivity);
  static Prim Sphere(double cx, double cy, double cz, double radius, ObjectKind object,
                     float reflectivity);
  // The footprint's axis-aligned bounds.
  void Bounds(double* x0, double* y0, double* x1, double* y1) const;
};

// Hit codes of a beam (ColumnHits::prim): a primitive index, or one of these.
constexpr int32_t kHitNone = -1;
constexpr int32_t kHitGround = -2;
// Primitive indices at or above this are dynamic: index - kDynamicBase into the DynamicSet.
constexpr int32_t kDynamicBase = 1 << 30;

// The beams of one LiDAR as the column caster needs them.
struct BeamGeometry {
  int beams = 0;
  std::vector<double> tan_el, cos_el, sin_el;
  std::vector<double> rho_max;  // horizontal distance at the maximum range, per beam
};

// Which surface of a primitive a beam hit (ColumnHits::face).
enum Face : uint8_t {
  kFacePlusX = 0,  // box sides, in the box's own axes
  kFaceMinusX = 1,
  kFacePlusY = 2,
  kFaceMinusY = 3,
  kFaceTop = 4,  // also the ground
  kFaceBottom = 5,
  kFaceCurved = 6,  // cylinder mantle, sphere
};

// Per-beam results of one column: horizontal distance rho of the first surface (range is
// rho / cos(elevation)), what was hit (a primitive index, kHitGround or kHitNone) and its face.
struct ColumnHits {
  std::vector<double> rho;
  std::vector<int32_t> prim;
  std::vector<uint8_t> face;
  void Resize(int beams);
};

// Moving objects of one sweep, bucketed by their azimuth as seen from the sensor so a column
// only tests the few that lie in its direction.
class DynamicSet {
 public:
  // `prims` near the sensor at (ox, oy); ones whose footprint, grown by `clearance`, holds the
  // sensor are dropped (they would overlap the vehicle carrying it).
  void Build(std::vector<Prim> prims, double ox, double oy, double clearance);
  const std::vector<Prim>& prims() const { return prims_; }
  // The indices to test for a horizontal direction (dx, dy).
  void Candidates(double dx, double dy, const uint32_t** begin, const uint32_t** end) const;

 private:
  static constexpr int kBuckets = 720;
  std::vector<Prim> prims_;
  std::vector<uint32_t> start_, items_;
};

class World {
 public:
  World() = default;
  // Indexes `prims` in square cells of `cell` metres over their bounds.
  World(std::vector<Prim> prims, double cell);

  const std::vector<Prim>& prims() const { return prims_; }
  int cells_x() const { return nx_; }
  int cells_y() const { return ny_; }
  double cell_size() const { return cell_; }

  // Traces the column of azimuth (dx, dy) (a unit horizontal vector) from (ox, oy, oz) for every
  // beam of `beams`: the first of the ground, the indexed primitives and `dynamic`, within each
  // beam's maximum range. `hits` must be sized for the beams.
  void CastColumn(double ox, double oy, double oz, double dx, double dy, const BeamGeometry& beams,
                  const DynamicSet* dynamic, ColumnHits* hits) const;

 private:
  std::vector<Prim> prims_;
  double x0_ = 0.0, y0_ = 0.0, cell_ = 1.0;
  int nx_ = 0, ny_ = 0;
  std::vector<uint32_t> start_;  // CSR: cell c holds items_[start_[c] .. start_[c + 1])
  std::vector<uint32_t> items_;
};

// The outward unit normal of face `face` of `p` at the world point (x, y, z) on it.
void FaceNormal(const Prim& p, uint8_t face, double x, double y, double z, double n[3]);

}  // namespace gridloc::sim
