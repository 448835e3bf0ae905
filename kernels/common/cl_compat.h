/* Lets kernels/common headers compile both as OpenCL C and as C++ (the CPU twins include them).
 * Fixed-width types, address-space qualifiers and the few builtins the per-item helpers use. */
#ifndef GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_
#define GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_

#ifdef __OPENCL_VERSION__
typedef ushort gl_ushort;
typedef int gl_int;
typedef uint gl_uint;
typedef long gl_long;
typedef ulong gl_ulong;
#define GL_GLOBAL __global
#define GL_CONSTANT __constant
#define GL_INLINE inline
#define GL_FLOORF(x) floor(x)
#define GL_SQRTF(x) sqrt(x)
#define GL_FABSF(x) fabs(x)
#define GL_RINTF(x) rint(x)
#else
#include <cmath>
#include <cstdint>
typedef uint16_t gl_ushort;
typedef int32_t gl_int;
typedef uint32_t gl_uint;
typedef int64_t gl_long;
typedef uint64_t gl_ulong;
#define GL_GLOBAL
#define GL_CONSTANT
#define GL_INLINE inline
#define GL_FLOORF(x) std::floor(static_cast<float>(x))
#define GL_SQRTF(x) std::sqrt(static_cast<float>(x))
#define GL_FABSF(x) std::fabs(static_cast<float>(x))
#define GL_RINTF(x) std::rint(static_cast<float>(x))
#endif

/* Eight unsigned lanes (32 and 64 bits) with element-wise arithmetic: OpenCL's uint8 and ulong8,
 * GCC's vector extensions in C++ (statement expressions, not functions: a function taking or
 * returning a 32-byte vector has another ABI in the host files built without AVX).
 * GL_LOAD_U16X8 widens 8 consecutive ushorts (global memory), GL_LOAD_U32X8 loads 8 uints and
 * GL_STORE_U64X8 stores 8 ulongs (private memory), GL_WIDEN_U32X8 widens to 64 bits;
 * GL_ZERO_U32X8 and GL_ZERO_U64X8 are zeros. */
#ifdef __OPENCL_VERSION__
typedef uint8 gl_u32x8;
typedef ulong8 gl_u64x8;
#define GL_LOAD_U16X8(p) convert_uint8(vload8(0, p))
#define GL_LOAD_U32X8(p) vload8(0, p)
#define GL_WIDEN_U32X8(v) convert_ulong8(v)
#define GL_STORE_U64X8(v, p) vstore8(v, 0, p)
#define GL_ZERO_U32X8 ((uint8)(0))
#define GL_ZERO_U64X8 ((ulong8)(0))
#else
#include <cstring>
typedef gl_ushort gl_u16x8 __attribute__((vector_size(16)));
typedef gl_uint gl_u32x8 __attribute__((vector_size(32)));
typedef gl_ulong gl_u64x8 __attribute__((vector_size(64)));
#define GL_LOAD_U16X8(p)                      \
  __extension__({                             \
    gl_u16x8 gl_v_;                           \
    std::memcpy(&gl_v_, (p), sizeof gl_v_);   \
    __builtin_convertvector(gl_v_, gl_u32x8); \
  })
#define GL_LOAD_U32X8(p)                    \
  __extension__({                           \
    gl_u32x8 gl_v_;                         \
    std::memcpy(&gl_v_, (p), sizeof gl_v_); \
    gl_v_;                                  \
  })
#define GL_WIDEN_U32X8(v) __builtin_convertvector(v, gl_u64x8)
#define GL_STORE_U64X8(v, p)                \
  do {                                      \
    const gl_u64x8 gl_v_ = (v);             \
    std::memcpy((p), &gl_v_, sizeof gl_v_); \
  } while (0)
#define GL_ZERO_U32X8 (gl_u32x8{})
#define GL_ZERO_U64X8 (gl_u64x8{})
#endif

#endif /* GRIDLOC_KERNELS_COMMON_CL_COMPAT_H_ */
