#pragma once
// Reproducible random numbers of the phantoms: splitmix64 to derive seeds, and uniform and normal deviates
// from the raw 64-bit output of std::mt19937_64 (whose sequence the C++ standard fixes), Box–Muller for the
// normals. No std:: distribution is used, so the values do not depend on the standard library.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

namespace osteomap::internal {

inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

class PhantomRng {
 public:
  explicit PhantomRng(std::uint64_t seed) : engine_(seed) {}
  double uniform() { return (double(engine_() >> 11) + 0.5) * 0x1.0p-53; }  // in (0, 1)
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  int index(int n) { return std::min(n - 1, int(uniform() * n)); }
  //! Standard normal deviate (Box–Muller, the second of each pair kept for the next call).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = uniform(), u2 = uniform();
    const double rho = std::sqrt(-2.0 * std::log(u1));
    const double phi = 2.0 * 3.14159265358979323846 * u2;
    spare_ = rho * std::sin(phi);
    has_spare_ = true;
    return rho * std::cos(phi);
  }
  //! Uniformly distributed unit vector.
  Eigen::Vector3d unit() {
    for (;;) {
      const Eigen::Vector3d v(normal(), normal(), normal());
      const double n = v.norm();
      if (n > 1e-6) return v / n;
    }
  }

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace osteomap::internal
