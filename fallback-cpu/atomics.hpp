// Relaxed atomic read-modify-write on plain arrays (the CPU side of OpenCL's atomic_* builtins).
#pragma once

#include <cstdint>

namespace gridloc::cpu {

template <typename T>
inline void AtomicMin(T* p, T v) {
  T cur = __atomic_load_n(p, __ATOMIC_RELAXED);
  while (v < cur &&
         !__atomic_compare_exchange_n(p, &cur, v, true, __ATOMIC_RELAXED, __ATOMIC_RELAXED)) {
  }
}

template <typename T>
inline void AtomicMax(T* p, T v) {
  T cur = __atomic_load_n(p, __ATOMIC_RELAXED);
  while (v > cur &&
         !__atomic_compare_exchange_n(p, &cur, v, true, __ATOMIC_RELAXED, __ATOMIC_RELAXED)) {
  }
}

template <typename T>
inline void AtomicAdd(T* p, T v) {
  __atomic_fetch_add(p, v, __ATOMIC_RELAXED);
}

}  // namespace gridloc::cpu
