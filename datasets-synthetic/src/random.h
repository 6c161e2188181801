// A small, portable random generator (SplitMix64) so that synthetic takes are the same
// bytes on every platform and whatever the thread count: std:: distributions are not
// specified bit for bit.
#pragma once

#include <cmath>
#include <cstdint>

namespace muybridge::synth {

class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  // Seeds from several numbers (take seed, camera, frame, purpose).
  SplitMix64(uint64_t a, uint64_t b, uint64_t c, uint64_t d)
      : state_(Mix(Mix(Mix(Mix(a) ^ b) ^ c) ^ d)) {}

  uint64_t Next() {
    state_ += 0x9E3779B97F4A7C15ull;
    return Mix(state_);
  }
  // Uniform in [0, 1), 53 bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Two independent standard normal numbers (Marsaglia's polar method).
  void Gaussian2(double* g0, double* g1) {
    double u, v, s;
    do {
      u = 2 * Uniform() - 1;
      v = 2 * Uniform() - 1;
      s = u * u + v * v;
    } while (s >= 1 || s == 0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    *g0 = u * f;
    *g1 = v * f;
  }

 private:
  static uint64_t Mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  uint64_t state_;
};

}  // namespace muybridge::synth
