// Counter-based random numbers of the simulator: every draw is a hash of (seed, stream, indices),
// so results depend neither on evaluation order nor on the number of threads.
#pragma once

#include <cmath>
#include <cstdint>

namespace gridloc::sim {

// SplitMix64 finalizer: a bijective 64-bit mix with full avalanche.
inline uint64_t Mix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

inline uint64_t Hash(uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0) {
  return Mix64(Mix64(Mix64(Mix64(a) ^ b) ^ c) ^ d);
}

// Uniform in [0, 1) from the top 53 bits.
inline double ToUniform(uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

// Standard normal from one hash (Box-Muller on its two 32-bit halves).
inline double ToNormal(uint64_t h) {
  const double u1 = (static_cast<double>(h >> 32) + 1.0) * 0x1.0p-32;  // (0, 1]
  const double u2 = static_cast<double>(h & 0xffffffffULL) * 0x1.0p-32;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

// Random streams: each purpose draws from its own key so adding draws to one keeps the others.
enum Stream : uint64_t {
  kStreamCity = 1,
  kStreamParked = 2,
  kStreamChanges = 3,
  kStreamRoute = 4,
  kStreamTraffic = 5,
  kStreamSpeed = 6,
  kStreamOdometry = 7,
  kStreamImu = 8,
  kStreamGps = 9,
  kStreamLidar = 10,
};

// A sequential generator over one key: draw i is Hash(key, i).
class Rng {
 public:
  explicit Rng(uint64_t key) : key_(key) {}
  Rng(uint64_t seed, uint64_t stream, uint64_t sub = 0) : key_(Hash(seed, stream, sub)) {}

  uint64_t Next() { return Mix64(key_ ^ Mix64(counter_++)); }
  double Uniform() { return ToUniform(Next()); }
  double Uniform(double a, double b) { return a + (b - a) * Uniform(); }
  double Normal() { return ToNormal(Next()); }
  bool Chance(double p) { return Uniform() < p; }
  // Integer in [0, n), n > 0.
  int Int(int n) { return static_cast<int>(Uniform() * n); }

 private:
  uint64_t key_;
  uint64_t counter_ = 0;
};

}  // namespace gridloc::sim
