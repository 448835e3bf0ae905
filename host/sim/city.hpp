// The simulator's procedural city district: a street network (irregular blocks, a bent diagonal
// avenue, bent streets, a park, an arterial road between fields) with curbs and sidewalks,
// buildings, trees, poles, signs and parked cars. World (map) frame: x east, y north, metres,
// road surface at z = 0.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "host/sim/world.hpp"

namespace gridloc::sim {

enum class RoadClass : uint8_t { kStreet, kAvenue, kArterial };
enum class Landuse : uint8_t { kUrban, kPark, kField };

// A street between two nodes. Its cross-section from the centreline outwards on each side:
// `lanes` travel lanes of `lane_width`, a parking lane of `parking_width` (may be 0), up to the
// curb at `half_width`; then a sidewalk of `sidewalk_width` raised by `curb_height`.
struct Road {
  int a = 0, b = 0;                   // node indices
  std::vector<Eigen::Vector2d> line;  // centreline from node a to node b (>= 2 points)
  RoadClass cls = RoadClass::kStreet;
  int lanes = 1;  // per direction
  double lane_width = 3.2, parking_width = 2.2, half_width = 5.4;
  double sidewalk_width = 3.0, curb_height = 0.15;
  Landuse left = Landuse::kUrban, right = Landuse::kUrban;  // seen from a towards b
  bool parking_left = true, parking_right = true;
  // Free length at end a (0) and end b (1) on the left (0) and right (1) side, where crossing
  // streets join; negative where the sidewalk runs on over a bend. clear_a, clear_b: either side.
  double clear[2][2] = {{0.0, 0.0}, {0.0, 0.0}};
  double clear_a = 0.0, clear_b = 0.0;
  int buildings = 0;  // placed along this road

  // Where things along segment k on `side` (+1 left, -1 right) may start and end (metres along
  // the segment): clear of the crossing streets at the road's ends.
  double StartU(int k, int side) const { return k == 0 ? clear[0][side > 0 ? 0 : 1] : 0.0; }
  double EndU(int k, int side, double len) const {
    return k + 1 == segments() ? len - clear[1][side > 0 ? 0 : 1] : len;
  }

  double Length() const;
  int segments() const { return static_cast<int>(line.size()) - 1; }
  // Start, unit direction and length of segment k.
  void Segment(int k, Eigen::Vector2d* p0, Eigen::Vector2d* dir, double* length) const;
  // Unit direction in which the road leaves node `n` (one of its ends).
  Eigen::Vector2d OutDir(int n) const;
};

// A building: an oriented box, its length along the street it faces.
struct Building {
  double cx = 0.0, cy = 0.0, yaw = 0.0;  // footprint centre, direction of `length`
  double length = 0.0, depth = 0.0, height = 0.0;
  int road = -1;
  int side = 1;  // +1: left of the road (seen from a to b), -1: right
};

// A parked car in the parking lane of a road segment.
struct ParkedCar {
  int id = 0;
  double x = 0.0, y = 0.0, yaw = 0.0;  // centre of the footprint, heading
  double length = 4.5, width = 1.8, height = 1.5;
  int style = 0;  // 0 sedan, 1 small car, 2 van
  float reflectivity = 0.4f;
  int road = -1, segment = 0, side = 1;
  double u = 0.0;  // along the segment, of the centre
};

// Free kerb space where a car can park: [u0, u1] along a road segment on one side.
struct FreeSpot {
  int road = -1, segment = 0, side = 1;
  double u0 = 0.0, u1 = 0.0;
};

struct City {
  double x_min = 0.0, y_min = 0.0, x_max = 0.0, y_max = 0.0;  // the street network's extent
  std::vector<Eigen::Vector2d> nodes;
  std::vector<std::vector<int>> node_roads;  // roads at each node
  std::vector<Road> roads;
  std::vector<Building> buildings;
  std::vector<Prim> prims;        // every static surface except the parked cars
  std::vector<ParkedCar> parked;  // the mapping run's parked cars
  std::vector<FreeSpot> free_spots;
  std::map<std::string, int> counts;  // objects per kind
};

// Builds the district of `width` x `height` metres centred on the origin.
City BuildCity(uint64_t seed, double width, double height);

// The surfaces of a car (body and cabin, or a van's box).
void AppendCarPrims(const ParkedCar& car, ObjectKind kind, std::vector<Prim>* out);

// The car of the given size parked at `u` along segment `segment` of `road` on `side`.
ParkedCar PlaceCar(const City& city, int road, int segment, int side, double u, double length,
                   double width, double height, int style, float reflectivity);

struct ParkedChanges {
  int removed = 0, moved = 0, added = 0;
};
// The parked cars "later": round(share * n) changes, a third each removed, moved to another
// free spot on the same road (or elsewhere), and newly added in free spots. Moved cars keep
// their id; added cars get new ids.
std::vector<ParkedCar> ChangeParkedCars(const City& city, double share, uint64_t seed,
                                        ParkedChanges* changes);

}  // namespace gridloc::sim
