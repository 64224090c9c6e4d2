// SARAH-LD's minibatch steps on a tanh MLP (IN -> 128 -> 128 -> OUT, Gaussian likelihood, isotropic
// Gaussian prior) as one CUDA kernel: one thread block per chain runs up to U consecutive steps
//
//     v      <- v - sum_r w_r [grad log p(x_r | theta_k) - grad log p(x_r | theta_{k-1})]
//                 + (theta_k - theta_{k-1}) / (prior_std^2 gamma)
//     theta  <- theta_k - eta v + noise_scale eps
//
// (sarah_ld.py's minibatch step, the prior's gradient written out). The three 128-wide products of a
// point, and the thin first and last layers (padded to 16 inputs and 8 outputs, the biases of the first
// as a column of ones), run on the tensor cores (mma.sync m16n8k8, TF32 inputs, float32 accumulation);
// the activations and the update on the CUDA cores. The activations and their gradients are stored in
// shared memory rounded to TF32, so the products' loops convert only the weights and the rows (kept
// float32: the update reads the previous iterate's W2 from there). The
// chain's state stays in global memory (L2 at these sizes): two parameter slots used in turn (the new
// iterate overwrites the previous one; a launch ends with the iterate in th0, the previous one in th1),
// and v. The rows of every step's minibatch and their weights are
// the caller's (XLA's, drawn with the keys of the XLA step); the Gaussian noise is drawn here, Philox4x32-10
// of (parameter, step) under the chain's seed, Box-Muller, four normals a counter (cuda_sarah.py has the
// same noise in XLA). Registered with XLA as an FFI custom call (cuda_sarah.py builds and calls it).
//
// Compile-time sizes: IN_DIM (at most 15), OUT_DIM (at most 8) and ROWS, the minibatch cap padded to a
// multiple of 16 (at most 96: a block's shared memory, 227 KB on sm_90, holds the rows' activations).
//
// The minibatch steps run a chain on one block, or on a cluster of two blocks (the full gradient: one
// block a chain). A launch takes the cluster when every chain's pair fits on the card at once (at most
// cudaOccupancyMaxActiveClusters chains: about half the multiprocessors), else one block a chain;
// -DSARAH_CLUSTER always takes the cluster, -DSARAH_ONE_BLOCK always one block. Block b of the pair owns
// the second hidden layer's units [64 b, 64 b + 64): W2's columns, b2 and W3's rows of them, and the same
// first-layer units' columns of [W1; b1] (b3: block 0); it computes H2 and dZ2 of its units only, and its
// part of W2's three products. The first layer runs in both (W1 in both blocks' shared memory). Two
// exchanges a point through distributed shared memory: the last layer's partial sums over the units (the
// rows' outputs), and dZ2 W2^T's partial sums
// over them (the other block's first-layer units); and one a step, the new [W1; b1] columns and b3.

#include <cooperative_groups.h>
#include <cstdint>
#include <cuda_runtime.h>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;
namespace cg = cooperative_groups;

#ifndef IN_DIM
#define IN_DIM 8
#endif
#ifndef OUT_DIM
#define OUT_DIM 4
#endif
#ifndef ROWS
#define ROWS 80
#endif

#if defined(SARAH_CLUSTER) && defined(SARAH_ONE_BLOCK)
#error "SARAH_CLUSTER and SARAH_ONE_BLOCK exclude each other"
#endif

constexpr int IN = IN_DIM, OUT = OUT_DIM, H = 128, RP = ROWS;
constexpr int NT = 256;   // threads: 8 warps
constexpr int LD = 136;   // row stride (floats) of the [RP][H] activations in shared memory
constexpr int LDW = 132;  // row stride of [W1; b1] [XK][H] in shared memory
constexpr int LDX = 24;   // row stride of the rows' inputs [RP][XK]
constexpr int XK = 16;    // the first layer's padded inputs: IN, a column of ones (its bias), zeros
constexpr int YK = 8;     // the last layer's padded outputs
constexpr int OW1 = 0, OB1 = IN * H, OW2 = OB1 + H, OB2 = OW2 + H * H, OW3 = OB2 + H, OB3 = OW3 + H * OUT;
constexpr int D = OB3 + OUT;  // parameters
static_assert(RP % 16 == 0 && RP <= 96, "ROWS: a multiple of 16, at most 96 (shared memory)");
static_assert(IN < XK && OUT <= YK, "IN_DIM at most 15, OUT_DIM at most 8");
static_assert(NT == 2 * H, "two threads a hidden unit");
// The warp tiles of layer 2 and of the dZ1 product (the hidden units as the products' m, the rows as n):
// WM m-tiles (16 WM units) a warp, the warps along the units first, then along the rows (sarah_mlp's wu0,
// wr0). -DSARAH_TILE2: WM = 2, two m-tiles share each loaded n-tile (fewer shared-memory loads a product)
#ifdef SARAH_TILE2
constexpr int WM = 2;
#else
constexpr int WM = 1;
#endif
#if defined(SARAH_TILE2) && defined(SARAH_CLUSTER)
#error "SARAH_TILE2 is not built for a cluster"
#endif

struct Smem {
  float w2[H * LDW];  // W2 [H][H] (stride LDW), or a cluster block's columns [H][H / 2] (stride H / 2 + 4) and
                      // its exchanges behind them (sarah_mlp)
  float a1[RP * LD];  // H1, then dZ1
  float a2[RP * LD];  // H2, then dZ2 (a cluster block: its units, stride H / 2 + 8)
  float w1[XK * LDW]; // W1 [IN][H], then b1, then zeros
  float b2[H];
  float w3[H * YK];   // W3 [H][OUT] padded with zero columns
  float b3[YK];
  float x[2][RP * LDX];  // the rows' inputs, a one, zeros (two buffers: a step's, the next one's)
  float y[2][RP * YK];
  float dy[RP * YK];
  float wr[RP];
  float wr2[RP];  // the full gradient's next chunk's row weights
};

static_assert(sizeof(Smem) <= 227 * 1024, "shared memory: at most 227 KB a block (sm_90)");

__device__ __forceinline__ uint32_t tf32(float f) {
  uint32_t r;
  asm("cvt.rna.tf32.f32 %0, %1;" : "=r"(r) : "f"(f));
  return r;
}

__device__ __forceinline__ void mma_tf32(float* c, const uint32_t* a, const uint32_t* b) {
  asm volatile(
      "mma.sync.aligned.m16n8k8.row.col.f32.tf32.tf32.f32 {%0,%1,%2,%3}, {%4,%5,%6,%7}, {%8,%9}, "
      "{%0,%1,%2,%3};\n"
      : "+f"(c[0]), "+f"(c[1]), "+f"(c[2]), "+f"(c[3])
      : "r"(a[0]), "r"(a[1]), "r"(a[2]), "r"(a[3]), "r"(b[0]), "r"(b[1]));
}

// x rounded to TF32 (to nearest, ties away), as a float: operands stored this way need no conversion in
// the products' inner loops
__device__ __forceinline__ float round_tf32(float x) { return __uint_as_float(tf32(x) & 0xffffe000u); }

// Philox4x32-10 (Salmon et al. 2011) of the counter (c0, c1, 0, 0) under the key (k0, k1)
__device__ __forceinline__ uint4 philox(uint32_t c0, uint32_t c1, uint32_t k0, uint32_t k1) {
  uint32_t c2 = 0u, c3 = 0u;
#pragma unroll
  for (int r = 0; r < 10; ++r) {
    const uint32_t hi0 = __umulhi(0xD2511F53u, c0), lo0 = 0xD2511F53u * c0;
    const uint32_t hi1 = __umulhi(0xCD9E8D57u, c2), lo1 = 0xCD9E8D57u * c2;
    c0 = hi1 ^ c1 ^ k0;
    c1 = lo1;
    c2 = hi0 ^ c3 ^ k1;
    c3 = lo0;
    k0 += 0x9E3779B9u;
    k1 += 0xBB67AE85u;
  }
  return make_uint4(c0, c1, c2, c3);
}

// Two standard normals from two words (Box-Muller): u1 in (0, 1], u2 in [0, 1), 24 bits each
__device__ __forceinline__ float2 box_muller(uint32_t a, uint32_t b) {
  const float u1 = 1.f - (float)(a >> 8) * 5.9604645e-8f, u2 = (float)(b >> 8) * 5.9604645e-8f;
  // on the special function unit: log2, sqrt, sin and cos (the angle in [-pi, pi), their accurate range)
  float l2, r, sn, cs;
  asm("lg2.approx.f32 %0, %1;" : "=f"(l2) : "f"(u1));
  asm("sqrt.approx.f32 %0, %1;" : "=f"(r) : "f"(-1.3862944f * l2));  // -2 ln u1 = -2 ln 2 log2 u1
  const float th = 6.2831855f * u2 - 3.1415927f;
  asm("sin.approx.f32 %0, %1;" : "=f"(sn) : "f"(th));
  asm("cos.approx.f32 %0, %1;" : "=f"(cs) : "f"(th));
  return make_float2(r * cs, r * sn);
}

// The noise of a group of four parameters: the anchor's counter gives (z0, z1) to the anchor and the next
// entry, (z2, z3) to the two entries 8 rows (of a layer's [in][out] matrix) below (cuda_sarah.py's
// noise_layout, the same rule in XLA)
__device__ __forceinline__ void group_noise(float (&z)[4], int anchor, uint32_t step, uint32_t k0, uint32_t k1) {
  const uint4 w = philox((uint32_t)anchor, step, k0, k1);
  const float2 a = box_muller(w.x, w.y), b = box_muller(w.z, w.w);
  z[0] = a.x;
  z[1] = a.y;
  z[2] = b.x;
  z[3] = b.y;
}

// tanh on the special function unit (relative error about 2^-11, the order of TF32's rounding);
// -DSARAH_EXACT_TANH: CUDA's tanhf (a few ulp), to tell that error's share of a run's statistics
__device__ __forceinline__ float fast_tanh(float x) {
#ifdef SARAH_EXACT_TANH
  return tanhf(x);
#else
  float y;
  asm("tanh.approx.f32 %0, %1;" : "=f"(y) : "f"(x));
  return y;
#endif
}

// Two consecutive parameters of a chain in global memory: one 8-byte access where every chain's
// parameters start 8-byte aligned (D even), else two 4-byte ones
__device__ __forceinline__ float2 load2(const float* p) {
  if constexpr (D % 2 == 0) {
    return *reinterpret_cast<const float2*>(p);
  } else {
    return make_float2(p[0], p[1]);
  }
}

__device__ __forceinline__ void store2(float* p, float2 v) {
  if constexpr (D % 2 == 0) {
    *reinterpret_cast<float2*>(p) = v;
  } else {
    p[0] = v.x;
    p[1] = v.y;
  }
}

__device__ __forceinline__ void copy4(float* dst_smem, const float* src) {
  const unsigned addr = static_cast<unsigned>(__cvta_generic_to_shared(dst_smem));
  asm volatile("cp.async.ca.shared.global [%0], [%1], 4;\n" ::"r"(addr), "l"(src));
}

__device__ __forceinline__ void copy_commit() { asm volatile("cp.async.commit_group;\n" ::); }

// the step's rows into a buffer: the real entries (the padding, a column of ones and zeros, is set once)
__device__ __forceinline__ void copy_rows(float* x, float* y, const float* xrow, const float* yrow, int bc, int tid) {
  for (int e = tid; e < bc * IN; e += NT) copy4(&x[(e / IN) * LDX + e % IN], xrow + e);
  for (int e = tid; e < bc * OUT; e += NT) copy4(&y[(e / OUT) * YK + e % OUT], yrow + e);
}

__device__ __forceinline__ void copy16(float* dst_smem, const float* src) {
  const unsigned addr = static_cast<unsigned>(__cvta_generic_to_shared(dst_smem));
  asm volatile("cp.async.cg.shared.global [%0], [%1], 16;\n" ::"r"(addr), "l"(src));
}

// Two entries of a k-block: logical k = t and t + 4 are the physical k = 2t and 2t + 1 (a permutation of
// the sum's terms, the same for both operands), one 8-byte load where k is the contiguous axis.
// CVT: convert to TF32 here (else the operand is stored rounded, round_tf32).
// SK: the stride of k; DK: the distance of the pair's two k (1: the permuted pair above, 4: k = t and t + 4).
template <int SK, int DK, bool CVT>
__device__ __forceinline__ void pair(const float* p, uint32_t& lo, uint32_t& hi) {
  float a, b;
  if constexpr (SK == 1 && DK == 1) {
    const float2 v = *reinterpret_cast<const float2*>(p);
    a = v.x;
    b = v.y;
  } else {
    a = p[0];
    b = p[DK * SK];
  }
  lo = CVT ? tf32(a) : __float_as_uint(a);
  hi = CVT ? tf32(b) : __float_as_uint(b);
}

// acc[MT][NTL][4] += A[m][k] B[k][n] over k in [0, K), for the warp's MT m-tiles from row m0 and NTL
// n-tiles from column n0; A(m, k) = A_[m * SAM + k * SAK], B(k, n) = B_[k * SBK + n * SBN]; CA, CB: the
// operand is float32 in memory (converted here), else stored rounded to TF32. Where neither operand has k
// contiguous, k = t and t + 4 are loaded (no permutation: strides of 8 mod 32 floats then miss bank
// conflicts), else the permuted pairs.
template <int MT, int NTL, int K, int SAM, int SAK, int SBK, int SBN, bool CA, bool CB>
__device__ __forceinline__ void warp_gemm(float (&acc)[MT][NTL][4], const float* A_, const float* B_, int m0,
                                          int n0, int lane) {
  const int g = lane >> 2, t = lane & 3;
  constexpr int DK = (SAK == 1 || SBK == 1) ? 1 : 4;
#pragma unroll 2
  for (int k0 = 0; k0 < K; k0 += 8) {
    uint32_t a[MT][4], b[NTL][2];
    const int k = k0 + (DK == 1 ? 2 * t : t);
#pragma unroll
    for (int i = 0; i < MT; ++i) {
      const int r = m0 + 16 * i + g;
      pair<SAK, DK, CA>(A_ + r * SAM + k * SAK, a[i][0], a[i][2]);
      pair<SAK, DK, CA>(A_ + (r + 8) * SAM + k * SAK, a[i][1], a[i][3]);
    }
#pragma unroll
    for (int j = 0; j < NTL; ++j) pair<SBK, DK, CB>(B_ + k * SBK + (n0 + 8 * j + g) * SBN, b[j][0], b[j][1]);
#pragma unroll
    for (int i = 0; i < MT; ++i)
#pragma unroll
      for (int j = 0; j < NTL; ++j) mma_tf32(acc[i][j], a[i], b[j]);
  }
}

template <int MT, int NTL>
__device__ __forceinline__ void zero(float (&acc)[MT][NTL][4]) {
#pragma unroll
  for (int i = 0; i < MT; ++i)
#pragma unroll
    for (int j = 0; j < NTL; ++j)
#pragma unroll
      for (int q = 0; q < 4; ++q) acc[i][j][q] = 0.f;
}

// The accumulator entry q of tile (i, j): row 16 i + g (+ 8 for q >= 2), column 8 j + 2 t (+ 1 for odd q).
#define TILE_ROW(i, q) (16 * (i) + g + 8 * ((q) >> 1))
#define TILE_COL(j, q) (8 * (j) + 2 * t + ((q) & 1))

// -DSARAH_PROF: block 0's thread 0 adds each phase's clock cycles (from one block barrier to the next, a
// barrier added where the kernel has none) to sarah_prof[phase]; sarah_prof_read copies them out.
#ifdef SARAH_PROF
constexpr int PROF_SLOTS = 32;
__device__ unsigned long long sarah_prof[PROF_SLOTS];
#define MARK(i)                                      \
  do {                                               \
    __syncthreads();                                 \
    if (blockIdx.x == 0 && tid == 0) {               \
      const long long now = clock64();               \
      sarah_prof[i] += (unsigned long long)(now - t_last); \
      t_last = now;                                  \
    }                                                \
  } while (0)
#else
#define MARK(i) \
  do {          \
  } while (0)
#endif

// FULL = false: up to U minibatch steps of the chain (U steps' rows of BC rows each, their weights bw [BC]),
// on CL blocks a chain (2: a cluster of two).
// FULL = true: the gradient of sum_r bw_r log p(y_r | x_r, th0) over the chain's BC rows, in U = ceil(BC / RP)
// chunks of RP rows, written to vel; sc: 1 / std^2 a chain; th1, seed and cnt are not read. One block a chain.
template <bool FULL, int CL>
__device__ __forceinline__ void sarah_mlp(float* __restrict__ th0, float* __restrict__ th1, float* __restrict__ vel,
                                          const float* __restrict__ xs, const float* __restrict__ ys,
                                          const float* __restrict__ bw, const uint32_t* __restrict__ seed,
                                          const float* __restrict__ sc, const int32_t* __restrict__ cnt, int U,
                                          int BC) {
  extern __shared__ __align__(16) unsigned char smem_raw[];
  Smem& s = *reinterpret_cast<Smem*>(smem_raw);
  // C blocks a chain; the block's U2 second-layer units (W2's columns, b2, W3's rows; the update's
  // first-layer columns too) are [u0, u0 + U2), stored from 0 in w2 (stride L2W), a2 (L2A), b2 and w3
  static_assert(CL == 1 || CL == 2, "a chain on one block or a cluster of two");
  static_assert(CL == 1 || WM == 1, "SARAH_TILE2 is not built for a cluster");
  constexpr int C = FULL ? 1 : CL, U2 = H / C, L2W = U2 + 4, L2A = U2 + 8;
  // a cluster's exchanges, in w2's space behind the block's columns: the other block's partial dZ1 of
  // this block's units zp [RP][LZ] (the other block writes them), the block's partial outputs yp [RP][YK]
  // (the other block reads them)
  constexpr int LZ = U2 + 4;
  static_assert(C == 1 || H * L2W + RP * (LZ + YK) <= H * LDW, "the exchanges fit behind W2's columns");
  float* const zp = s.w2 + H * L2W;
  float* const yp = zp + RP * LZ;
  // layer 2's warp tiles: WU groups of 16 WM units (the block's), RG groups of rows (WN n-tiles); the dZ1
  // product's the same over all H first-layer units (ZU, ZG, ZN)
  constexpr int WU = U2 / (16 * WM), RG = NT / 32 / WU, WN = RP / (8 * RG);
  constexpr int ZU = H / (16 * WM), ZG = NT / 32 / ZU, ZN = RP / (8 * ZG);
  // n-tiles a warp: dZ2's and the first layer's gradient's (its units 8 NJ warp..), W2's gradient's
  constexpr int NJ = U2 / 64, GJ = U2 / 16;
  constexpr int W3W = U2 / 16;  // the warps of W3's gradient (16 of the block's units each)
  static_assert(RP % (8 * RG) == 0 && RP % (8 * ZG) == 0, "ROWS: whole n-tiles a warp");
  const int tid = threadIdx.x, warp = tid >> 5, lane = tid & 31;
  const int g = lane >> 2, t = lane & 3;
  const int c = blockIdx.x / C;
  int rank = 0;
  if constexpr (C == 2) rank = (int)cg::this_cluster().block_rank();
  const int u0 = rank * U2;
  // layer 2's tile: units, rows; dZ1's (the warps along the units only where they cover them)
  const int wu0 = RG == 1 ? 16 * WM * warp : 16 * WM * (warp % WU), wr0 = RG == 1 ? 0 : (warp / WU) * (RP / RG);
  const int zu0 = ZG == 1 ? 16 * WM * warp : 16 * WM * (warp % ZU), zr0 = ZG == 1 ? 0 : (warp / ZU) * (RP / ZG);
  // a barrier of the chain's blocks (their shared memory's writes before it are seen after it), and the
  // other block's address of a shared-memory location
  auto chain_sync = [&]() {
    if constexpr (C == 2)
      cg::this_cluster().sync();
    else
      __syncthreads();
  };
  auto other = [&](float* p) -> float* {
    if constexpr (C == 2)
      return cg::this_cluster().map_shared_rank(p, (unsigned)(rank ^ 1));
    else
      return p;
  };
  th0 += (size_t)c * D;
  th1 += (size_t)c * D;
  vel += (size_t)c * D;
  const float eta = FULL ? 0.f : sc[4 * c], noise_scale = FULL ? 0.f : sc[4 * c + 1];
  const float inv_var = FULL ? sc[c] : sc[4 * c + 2], prior_pull = FULL ? 0.f : sc[4 * c + 3];
  const int steps = FULL ? 1 : min(cnt[c], U);
  const int points = FULL ? U : 2;  // a step's points: theta_k and theta_k-1, or the full gradient's chunks
  // the full gradient's chunk k: its rows (at most RP) and their weights, by cp.async (zeros past the rows)
  auto chunk_rows = [&](int k) { return min(RP, BC - k * RP); };
  auto copy_chunk = [&](int k, float* wdst) {
    const size_t first = (size_t)c * BC + (size_t)k * RP;
    const int n = chunk_rows(k);
    copy_rows(s.x[k & 1], s.y[k & 1], xs + first * IN, ys + first * OUT, n, tid);
    for (int r = tid; r < RP; r += NT) {
      if (r < n)
        copy4(&wdst[r], bw + first + r);
      else
        wdst[r] = 0.f;
    }
  };
#ifdef SARAH_PROF
  long long t_last = clock64();
  if (blockIdx.x == 0 && tid == 0) sarah_prof[PROF_SLOTS - 1] += steps;
#endif
  if (!FULL)
    for (int r = tid; r < RP; r += NT) s.wr[r] = r < BC ? bw[(size_t)c * BC + r] : 0.f;
  for (int e = tid; e < XK * LDW; e += NT) s.w1[e] = 0.f;
  for (int e = tid; e < U2 * YK; e += NT) s.w3[e] = 0.f;
  for (int e = tid; e < YK; e += NT) s.b3[e] = 0.f;
  for (int e = tid; e < 2 * RP * LDX; e += NT) (&s.x[0][0])[e] = (e % LDX) == IN ? 1.f : 0.f;
  for (int e = tid; e < 2 * RP * YK; e += NT) (&s.y[0][0])[e] = 0.f;
  __syncthreads();  // the padding is set before the rows arrive
  if (FULL)
    copy_chunk(0, s.wr);
  else if (steps > 0)
    copy_rows(s.x[0], s.y[0], xs + (size_t)c * U * BC * IN, ys + (size_t)c * U * BC * OUT, BC, tid);
  copy_commit();

  for (int step = 0; step < steps; ++step) {
    float* cur = (step & 1) ? th1 : th0;
    float* prv = (step & 1) ? th0 : th1;
    // the gradient of the two points' difference: W2 (warp: rows 32 (warp >> 1).., the block's columns
    // U2 / 2 (warp & 1)..), W1 with b1 as its row IN (warp: the block's columns 8 NJ warp..), W3 (warps
    // below U2 / 16: the block's rows 16 warp..), b2 (lanes < 4: the block's columns 8 NJ warp + 8 j +
    // 2 lane + o), b3 (the last warp's lanes < 8)
    float gw2[2][GJ][4], gw1[1][NJ][4], gw3[1][1][4], gb2[NJ][2] = {}, gb3 = 0.f;
    zero(gw2);
    zero(gw1);
    zero(gw3);

    for (int p = 0; p < points; ++p) {
      const float* P = (p && !FULL) ? prv : cur;
      const float sgn = (p && !FULL) ? -1.f : 1.f;
      const int pm = FULL ? 0 : p;  // the profile's phase
      // the rows (TF32 conversion in the products): the step's, or the chunk's, and their weights
      const float* sx = s.x[(FULL ? p : step) & 1];
      const float* sy = s.y[(FULL ? p : step) & 1];
      const float* wr = (FULL && (p & 1)) ? s.wr2 : s.wr;
      __syncthreads();  // the last users of shared memory are done
      // LOAD the point's weights (float32, by cp.async), and at the first point prefetch the next step's
      // rows. After the first step the iterate's weights are already here (the update wrote them). The
      // full gradient loads its point once and prefetches every next chunk. A cluster's block loads its
      // own parameters, and [W1; b1] and b3 whole, those from L2 (the other block wrote some of them)
      if (FULL ? p == 0 : (p == 1 || step == 0)) {
        // the block's columns of W2: row e / Q, columns 4 (e % Q).. of them (Q = U2 / 4)
        constexpr int Q = U2 / 4;
        const float* w2p = P + OW2 + u0;
        if ((reinterpret_cast<uintptr_t>(w2p) & 15) == 0) {
#pragma unroll
          for (int e = tid; e < H * Q; e += NT)
            copy16(&s.w2[(e / Q) * L2W + 4 * (e % Q)], w2p + (C == 1 ? 4 * e : (e / Q) * H + 4 * (e % Q)));
        } else {  // a chain's parameters start off 16 bytes (D not a multiple of 4)
          for (int e = tid; e < H * U2; e += NT)
            copy4(&s.w2[(e / U2) * L2W + e % U2], w2p + (C == 1 ? e : (e / U2) * H + e % U2));
        }
        if constexpr (C == 1) {
          for (int e = tid; e < (IN + 1) * H; e += NT) copy4(&s.w1[(e / H) * LDW + e % H], P + OW1 + e);  // W1, b1
          if (tid < OUT) copy4(&s.b3[tid], P + OB3 + tid);
        } else {
          for (int e = tid; e < (IN + 1) * H; e += NT) s.w1[(e / H) * LDW + e % H] = __ldcg(P + OW1 + e);
          if (tid < OUT) s.b3[tid] = __ldcg(P + OB3 + tid);
        }
        for (int e = tid; e < U2; e += NT) copy4(&s.b2[e], P + OB2 + u0 + e);
        for (int e = tid; e < U2 * OUT; e += NT) copy4(&s.w3[(e / OUT) * YK + e % OUT], P + OW3 + u0 * OUT + e);
      }
      copy_commit();
      if (FULL || p == 0) {
        if (FULL && p + 1 < points) {
          copy_chunk(p + 1, ((p + 1) & 1) ? s.wr2 : s.wr);
        } else if (!FULL && step + 1 < steps) {
          const size_t next = (size_t)c * U + step + 1;
          copy_rows(s.x[(step + 1) & 1], s.y[(step + 1) & 1], xs + next * BC * IN, ys + next * BC * OUT, BC, tid);
        }
        copy_commit();
        asm volatile("cp.async.wait_group 1;\n" ::);  // all but the prefetch
      } else {
        asm volatile("cp.async.wait_group 0;\n" ::);
      }
      // a chunk whose rows all weigh nothing adds nothing (the full gradient's last block's tail)
      if (FULL) {
        if (!__syncthreads_or(tid < RP && wr[tid] != 0.f)) continue;
      } else {
        __syncthreads();
      }
      MARK(10 * pm + 0);
      // LAYER 1: H1 = tanh([X 1] [W1; b1]); warp: all rows, columns 16 warp.. (every block of a chain)
      {
        float acc[RP / 16][2][4];
        zero(acc);
        warp_gemm<RP / 16, 2, XK, LDX, 1, LDW, 1, true, true>(acc, sx, s.w1, 0, 16 * warp, lane);
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < 2; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q)
              s.a1[TILE_ROW(i, q) * LD + 16 * warp + TILE_COL(j, q)] = round_tf32(fast_tanh(acc[i][j][q]));
      }
      __syncthreads();
      MARK(10 * pm + 1);
      // LAYER 2: H2 = tanh(H1 W2 + b2), as H2^T = W2^T H1^T (the hidden units as the products' m, the rows
      // as n), the block's units; warp: units wu0.., rows wr0.. (one block, WM = 1: units 16 warp.., all rows)
      {
        float acc[WM][WN][4];
        zero(acc);
        warp_gemm<WM, WN, H, 1, L2W, 1, LD, true, false>(acc, s.w2, s.a1, wu0, wr0, lane);
#pragma unroll
        for (int i = 0; i < WM; ++i)
#pragma unroll
          for (int j = 0; j < WN; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q) {
              const int unit = wu0 + TILE_ROW(i, q);
              s.a2[(wr0 + TILE_COL(j, q)) * L2A + unit] = round_tf32(fast_tanh(acc[i][j][q] + s.b2[unit]));
            }
      }
      __syncthreads();
      MARK(10 * pm + 2);
      // LAYER 3 and the output error dy = sign w_r (y - mean) / std^2; warp: rows 16 warp.. A cluster's
      // blocks each sum over their units, exchange the partial sums and add them in the same order
      if constexpr (C == 1) {
        if (warp < RP / 16) {
          float acc[1][1][4];
          zero(acc);
          warp_gemm<1, 1, H, L2A, 1, YK, 1, false, true>(acc, s.a2, s.w3, 16 * warp, 0, lane);
#pragma unroll
          for (int q = 0; q < 4; ++q) {
            const int r = 16 * warp + TILE_ROW(0, q), j = TILE_COL(0, q);
            s.dy[r * YK + j] = sgn * wr[r] * inv_var * (sy[r * YK + j] - acc[0][0][q] - s.b3[j]);
          }
        }
      } else {
        float acc[1][1][4];
        zero(acc);
        if (warp < RP / 16) {
          warp_gemm<1, 1, U2, L2A, 1, YK, 1, false, true>(acc, s.a2, s.w3, 16 * warp, 0, lane);
#pragma unroll
          for (int q = 0; q < 4; ++q) yp[(16 * warp + TILE_ROW(0, q)) * YK + TILE_COL(0, q)] = acc[0][0][q];
        }
        chain_sync();  // both blocks' partial outputs are written
        if (warp < RP / 16) {
          const float* yo = other(yp);
#pragma unroll
          for (int q = 0; q < 4; ++q) {
            const int r = 16 * warp + TILE_ROW(0, q), j = TILE_COL(0, q);
            const float mean = rank == 0 ? acc[0][0][q] + yo[r * YK + j] : yo[r * YK + j] + acc[0][0][q];
            s.dy[r * YK + j] = sgn * wr[r] * inv_var * (sy[r * YK + j] - mean - s.b3[j]);
          }
        }
      }
      __syncthreads();
      MARK(10 * pm + 3);
      // the last layer's gradients: W3 += H2^T dy (warp: the block's rows 16 warp..), b3 (the last warp)
      if (W3W == NT / 32 || warp < W3W)
        warp_gemm<1, 1, RP, 1, L2A, YK, 1, false, true>(gw3, s.a2, s.dy, 16 * warp, 0, lane);
      if (warp == NT / 32 - 1) {
        float acc = 0.f;
        for (int r = lane >> 3; r < RP; r += 4) acc += s.dy[r * YK + (lane & 7)];
        acc += __shfl_xor_sync(0xffffffffu, acc, 8);
        acc += __shfl_xor_sync(0xffffffffu, acc, 16);
        gb3 += acc;
      }
      // dZ2 overwrites H2: one block, only the warp's own units, the ones its gW3 read; a cluster's block,
      // other warps' units too
      if constexpr (C == 1)
        __syncwarp();
      else
        __syncthreads();
      MARK(10 * pm + 4);
      // dZ2 = (dy W3^T) * (1 - H2^2), in place of H2 (warp: the block's units 8 NJ warp..); b2's gradient,
      // its column sums (the float32 values, summed over the thread's rows, then over the lanes g of the warp)
      {
        float acc[RP / 16][NJ][4];
        zero(acc);
        warp_gemm<RP / 16, NJ, YK, YK, 1, 1, YK, true, true>(acc, s.dy, s.w3, 0, 8 * NJ * warp, lane);
        float cs[NJ][2] = {};
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < NJ; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q) {
              float& h2 = s.a2[TILE_ROW(i, q) * L2A + 8 * NJ * warp + TILE_COL(j, q)];
              const float dz = acc[i][j][q] * (1.f - h2 * h2);
              cs[j][q & 1] += dz;
              h2 = round_tf32(dz);
            }
#pragma unroll
        for (int j = 0; j < NJ; ++j)
#pragma unroll
          for (int o = 0; o < 2; ++o) {
            float v = cs[j][o];
            v += __shfl_xor_sync(0xffffffffu, v, 4);
            v += __shfl_xor_sync(0xffffffffu, v, 8);
            v += __shfl_xor_sync(0xffffffffu, v, 16);
            gb2[j][o] += v;
          }
      }
      __syncthreads();
      MARK(10 * pm + 5);
      // W2's gradient: gW2[k][n] += sum_r H1[r][k] dZ2[r][n] (the block's columns n)
      warp_gemm<2, GJ, RP, 1, LD, L2A, 1, false, false>(gw2, s.a1, s.a2, 32 * (warp >> 1), (U2 / 2) * (warp & 1),
                                                        lane);
      MARK(10 * pm + 6);
      // BACKWARD through W2: dZ1 = (dZ2 W2^T) * (1 - H1^2), in place of H1, as dZ1^T = W2 dZ2^T; warp:
      // units zu0.., rows zr0.. (one block: layer 2's tiles). A cluster's block sums over its units only: a
      // warp whose units are the other block's writes its partial sums there, the owner adds them
      {
        float acc[WM][ZN][4];
        zero(acc);
        warp_gemm<WM, ZN, U2, L2W, 1, 1, L2A, true, false>(acc, s.w2, s.a2, zu0, zr0, lane);
        const bool mine = C == 1 || (zu0 / U2) == rank;
        if constexpr (C == 2) {
          if (!mine) {
            float* zo = other(zp);
            const int ou0 = (rank ^ 1) * U2;
#pragma unroll
            for (int i = 0; i < WM; ++i)
#pragma unroll
              for (int j = 0; j < ZN; ++j)
#pragma unroll
                for (int q = 0; q < 4; ++q)
                  zo[(zr0 + TILE_COL(j, q)) * LZ + zu0 - ou0 + TILE_ROW(i, q)] = acc[i][j][q];
          }
        }
        chain_sync();  // every warp's reads of H1 (the W2 gradient) are done; a cluster's partial sums written
        MARK(10 * pm + 7);
        if (mine) {
#pragma unroll
          for (int i = 0; i < WM; ++i)
#pragma unroll
            for (int j = 0; j < ZN; ++j)
#pragma unroll
              for (int q = 0; q < 4; ++q) {
                const int r = zr0 + TILE_COL(j, q), u = zu0 + TILE_ROW(i, q);
                float& h1 = s.a1[r * LD + u];
                const float z = C == 1 ? acc[i][j][q] : acc[i][j][q] + zp[r * LZ + u - u0];
                h1 = round_tf32(z * (1.f - h1 * h1));
              }
        }
      }
      if constexpr (C == 1 && WM == 1)
        __syncwarp();  // gW1 reads only the warp's own units of dZ1
      else
        __syncthreads();  // gW1's units come from other warps' tiles
      MARK(10 * pm + 8);
      // the first layer's gradients, b1's as the row of ones: [W1; b1] += [X 1]^T dZ1 (the block's columns)
      warp_gemm<1, NJ, RP, 1, LDX, LD, 1, true, false>(gw1, sx, s.a1, 0, u0 + 8 * NJ * warp, lane);
      MARK(10 * pm + 9);
    }

    // the thin layers' and the biases' entries of the thread (at most NS): their index (-1: none) and
    // gradient; W1 and b1 from 0, W3 from S3, b2 from SB2, b3 at SB3
    constexpr int S3 = 4 * NJ, SB2 = S3 + 4, SB3 = SB2 + 2 * NJ, NS = SB3 + 1;
    auto thin_entries = [&](int (&at)[NS], float (&gr)[NS]) {
#pragma unroll
      for (int j = 0; j < NJ; ++j)
#pragma unroll
        for (int q = 0; q < 4; ++q) {
          const int i = TILE_ROW(0, q), h = u0 + 8 * NJ * warp + TILE_COL(j, q);
          at[4 * j + q] = i <= IN ? OW1 + i * H + h : -1;  // row IN: b1 (OB1 = OW1 + IN H)
          gr[4 * j + q] = gw1[0][j][q];
        }
#pragma unroll
      for (int q = 0; q < 4; ++q) {
        const int h = u0 + 16 * warp + TILE_ROW(0, q), j = TILE_COL(0, q);
        at[S3 + q] = ((W3W == NT / 32 || warp < W3W) && j < OUT) ? OW3 + h * OUT + j : -1;
        gr[S3 + q] = gw3[0][0][q];
      }
#pragma unroll
      for (int j = 0; j < NJ; ++j)
#pragma unroll
        for (int o = 0; o < 2; ++o) {
          at[SB2 + 2 * j + o] = g == 0 ? OB2 + u0 + 8 * NJ * warp + 8 * j + 2 * t + o : -1;
          gr[SB2 + 2 * j + o] = gb2[j][o];
        }
      at[SB3] = (rank == 0 && warp == NT / 32 - 1 && lane < OUT) ? OB3 + lane : -1;
      gr[SB3] = gb3;
    };
    if constexpr (FULL) {
      // the full gradient, in the update's layout of the entries over the threads
#pragma unroll
      for (int i = 0; i < 2; ++i)
#pragma unroll
        for (int j = 0; j < GJ; ++j)
#pragma unroll
          for (int h = 0; h < 2; ++h) {
            const int k = 32 * (warp >> 1) + TILE_ROW(i, 2 * h), n = (U2 / 2) * (warp & 1) + TILE_COL(j, 0);
            store2(vel + OW2 + k * H + n, make_float2(gw2[i][j][2 * h], gw2[i][j][2 * h + 1]));
          }
      int at[NS];
      float gr[NS];
      thin_entries(at, gr);
#pragma unroll
      for (int q = 0; q < NS; ++q)
        if (at[q] >= 0) vel[at[q]] = gr[q];
    } else {
      // UPDATE: every parameter once, by the thread that holds its gradient; the new iterate goes into
      // the previous one's slot, except at the last step of an odd count: there the new iterate overwrites
      // the current one and the current one the previous one, so that a launch ends with the iterate in th0.
      const bool swap = step == steps - 1 && (step & 1) == 0;
      float* const dst = swap ? cur : prv;
      const uint32_t gstep = seed[3 * c + 2] + (uint32_t)step, k0 = seed[3 * c], k1 = seed[3 * c + 1];
      // W2 (the block's columns) in chunks (i, j0) of 4 tiles, software-pipelined: chunk ch + 1's global
      // loads are issued before chunk ch's arithmetic and stores (other entries; cur and prv alternate
      // between the slots, so the compiler would not move a load above an earlier store), one L2 round trip
      // exposed, not one a chunk. The previous iterate's W2 is read from shared memory (the second point's),
      // the new one written there too (the next step's first point).
      // the W2 entries (k, n), (k, n + 1) of the thread's tile (i, j), half h (n: the block's column)
      constexpr int JC = GJ / 4, NCH = 2 * JC;  // chunks a row of tiles, chunks
      auto w2_row = [&](int i, int h) { return 32 * (warp >> 1) + TILE_ROW(i, 2 * h); };
      auto w2_col = [&](int j) { return (U2 / 2) * (warp & 1) + TILE_COL(j, 0); };
      {
        float2 th[2][4][2], ve[2][4][2];
        auto load_chunk = [&](int ch, float2 (&tb)[4][2], float2 (&vb)[4][2]) {
          const int i = ch / JC, j0 = 4 * (ch % JC);
#pragma unroll
          for (int j = 0; j < 4; ++j)
#pragma unroll
            for (int h = 0; h < 2; ++h) {
              const int at = OW2 + w2_row(i, h) * H + u0 + w2_col(j0 + j);
              tb[j][h] = load2(cur + at);
              vb[j][h] = load2(vel + at);
            }
        };
        load_chunk(0, th[0], ve[0]);
#pragma unroll
        for (int ch = 0; ch < NCH; ++ch) {
          const int i = ch / JC, j0 = 4 * (ch % JC), b = ch & 1;
          if (ch + 1 < NCH) load_chunk(ch + 1, th[b ^ 1], ve[b ^ 1]);
          float2 pr[4][2], no[4][2];
#pragma unroll
          for (int j = 0; j < 4; ++j) {
            float z[4];
            group_noise(z, OW2 + w2_row(i, 0) * H + u0 + w2_col(j0 + j), gstep, k0, k1);
            no[j][0] = make_float2(z[0], z[1]);
            no[j][1] = make_float2(z[2], z[3]);
#pragma unroll
            for (int h = 0; h < 2; ++h)
              pr[j][h] = *reinterpret_cast<const float2*>(&s.w2[w2_row(i, h) * L2W + w2_col(j0 + j)]);
          }
#pragma unroll
          for (int j = 0; j < 4; ++j)
#pragma unroll
            for (int h = 0; h < 2; ++h) {
              const int k = w2_row(i, h), n = w2_col(j0 + j), at = OW2 + k * H + u0 + n;
              const float2 t_ = th[b][j][h], v_ = ve[b][j][h];
              float2 v, nw;
              v.x = v_.x - gw2[i][j0 + j][2 * h] + (t_.x - pr[j][h].x) * prior_pull;
              v.y = v_.y - gw2[i][j0 + j][2 * h + 1] + (t_.y - pr[j][h].y) * prior_pull;
              nw.x = t_.x - eta * v.x + noise_scale * no[j][h].x;
              nw.y = t_.y - eta * v.y + noise_scale * no[j][h].y;
              store2(vel + at, v);
              store2(dst + at, nw);
              if (swap) store2(prv + at, t_);
              *reinterpret_cast<float2*>(&s.w2[k * L2W + n]) = nw;
            }
        }
      }
      MARK(20);
      // the thin layers' and the biases' entries: loads first, then stores
      int at[NS];
      float gr[NS];
      thin_entries(at, gr);
      float th[NS], pr[NS], ve[NS], no[NS];
#pragma unroll
      for (int q = 0; q < NS; ++q)
        if (at[q] >= 0) {
          th[q] = cur[at[q]];
          pr[q] = prv[at[q]];
          ve[q] = vel[at[q]];
        }
      {  // their noise: groups of four (W1 and b1: NJ, W3, b2), b3 one a lane
        float z[4];
#pragma unroll
        for (int j = 0; j < NJ; ++j) {
          group_noise(z, OW1 + g * H + u0 + 8 * NJ * warp + 8 * j + 2 * t, gstep, k0, k1);
#pragma unroll
          for (int q = 0; q < 4; ++q) no[4 * j + q] = z[q];
        }
        group_noise(z, OW3 + (u0 + 16 * warp + g) * OUT + 2 * t, gstep, k0, k1);
#pragma unroll
        for (int q = 0; q < 4; ++q) no[S3 + q] = z[q];
        if constexpr (NJ == 2) {  // the group u, u + 1, u + 8, u + 9 whole
          group_noise(z, OB2 + u0 + 16 * warp + 2 * t, gstep, k0, k1);
#pragma unroll
          for (int q = 0; q < 4; ++q) no[SB2 + q] = z[q];
        } else {  // its half: u, u + 1 (an even warp) or u + 8, u + 9 (an odd one)
          const int up = warp & 1;
          group_noise(z, OB2 + u0 + 8 * (warp - up) + 2 * t, gstep, k0, k1);
          no[SB2] = z[2 * up];
          no[SB2 + 1] = z[2 * up + 1];
        }
        no[SB3] = 0.f;
        if (warp == NT / 32 - 1) {
          group_noise(z, OB3 + lane, gstep, k0, k1);
          no[SB3] = z[0];
        }
      }
#pragma unroll
      for (int q = 0; q < NS; ++q)
        if (at[q] >= 0) {
          const float v = ve[q] - gr[q] + (th[q] - pr[q]) * prior_pull, nw = th[q] - eta * v + noise_scale * no[q];
          vel[at[q]] = v;
          dst[at[q]] = nw;
          if (swap) prv[at[q]] = th[q];
          // and into shared memory, the next step's first point (no other warp reads these any more); a
          // cluster's block writes [W1; b1] and b3 into the other block's too
          if (q < S3) {
            const int r = q & 3;
            float* w = &s.w1[TILE_ROW(0, r) * LDW + u0 + 8 * NJ * warp + TILE_COL(q >> 2, r)];
            *w = nw;
            if constexpr (C == 2) *other(w) = nw;
          } else if (q < SB2) {
            const int r = q - S3;
            s.w3[(16 * warp + TILE_ROW(0, r)) * YK + TILE_COL(0, r)] = nw;
          } else if (q < SB3) {
            const int e = q - SB2;
            s.b2[8 * NJ * warp + 8 * (e >> 1) + 2 * t + (e & 1)] = nw;
          } else {
            s.b3[lane] = nw;
            if constexpr (C == 2) *other(&s.b3[lane]) = nw;
          }
        }
      chain_sync();  // the new iterate is visible to the chain's blocks before the next step reads it
      MARK(21);
    }
  }
}

// the minibatch steps: one block a chain, and a cluster of two blocks a chain (not with -DSARAH_TILE2)
#define STEPS_ARGS                                                                                              \
  float *__restrict__ th0, float *__restrict__ th1, float *__restrict__ vel, const float *__restrict__ xs,     \
      const float *__restrict__ ys, const float *__restrict__ bw, const uint32_t *__restrict__ seed,            \
      const float *__restrict__ sc, const int32_t *__restrict__ cnt, int U, int BC
__global__ void __launch_bounds__(NT, 1) sarah_mlp_steps(STEPS_ARGS) {
  sarah_mlp<false, 1>(th0, th1, vel, xs, ys, bw, seed, sc, cnt, U, BC);
}
#ifndef SARAH_TILE2
__global__ void __cluster_dims__(2, 1, 1) __launch_bounds__(NT, 1) sarah_mlp_steps_cluster(STEPS_ARGS) {
  sarah_mlp<false, 2>(th0, th1, vel, xs, ys, bw, seed, sc, cnt, U, BC);
}
#endif

// the full gradient: th [chains][D] (read only), grad [chains][D], the rows [chains][N], 1 / std^2 a chain
__global__ void __launch_bounds__(NT, 1)
    sarah_mlp_grad(const float* __restrict__ th, float* __restrict__ grad, const float* __restrict__ xs,
                   const float* __restrict__ ys, const float* __restrict__ bw, const float* __restrict__ inv_var,
                   int U, int N) {
  sarah_mlp<true, 1>(const_cast<float*>(th), nullptr, grad, xs, ys, bw, nullptr, inv_var, nullptr, U, N);
}

#ifdef SARAH_PROF
extern "C" int sarah_prof_read(unsigned long long* out, int reset) {
  cudaError_t err = cudaDeviceSynchronize();
  if (err == cudaSuccess) err = cudaMemcpyFromSymbol(out, sarah_prof, sizeof(sarah_prof));
  if (err == cudaSuccess && reset) {
    static const unsigned long long zeros[PROF_SLOTS] = {};
    err = cudaMemcpyToSymbol(sarah_prof, zeros, sizeof(zeros));
  }
  return (int)err;
}
#endif

// a launch of `per_chain` blocks a chain with the whole Smem (the kernel's limit raised on its first launch),
// and its error
template <typename... P, typename... A>
static ffi::Error launch(void (*kernel)(P...), bool& configured, int64_t chains, int per_chain, cudaStream_t stream,
                         A... args) {
  if (!configured) {
    cudaFuncSetAttribute(kernel, cudaFuncAttributeMaxDynamicSharedMemorySize, (int)sizeof(Smem));
    configured = true;
  }
  kernel<<<(unsigned)(chains * per_chain), NT, sizeof(Smem), stream>>>(args...);
  const cudaError_t err = cudaGetLastError();
  if (err != cudaSuccess) return ffi::Error(ffi::ErrorCode::kInternal, cudaGetErrorString(err));
  return ffi::Error::Success();
}

// whether a launch of `chains` chains takes the cluster kernel (not built with -DSARAH_TILE2): -DSARAH_CLUSTER
// always, -DSARAH_ONE_BLOCK never, else when every chain's cluster is resident at once (the card's active
// clusters of two, asked once with the kernel's shared memory; an error of the ask: never)
#ifndef SARAH_TILE2
static bool use_cluster(int64_t chains) {
#if defined(SARAH_CLUSTER)
  return true;
#elif defined(SARAH_ONE_BLOCK)
  return false;
#else
  static const int resident = [] {
    cudaFuncSetAttribute(sarah_mlp_steps_cluster, cudaFuncAttributeMaxDynamicSharedMemorySize, (int)sizeof(Smem));
    cudaLaunchConfig_t cfg = {};
    cfg.gridDim = dim3(2, 1, 1);
    cfg.blockDim = dim3(NT, 1, 1);
    cfg.dynamicSmemBytes = sizeof(Smem);
    int n = 0;
    if (cudaOccupancyMaxActiveClusters(&n, sarah_mlp_steps_cluster, &cfg) != cudaSuccess) {
      cudaGetLastError();  // the ask failed: clear its error, one block a chain from now on
      n = 0;
    }
    return n;
  }();
  return chains <= resident;
#endif
}
#endif

static ffi::Error SarahMlpStepsImpl(cudaStream_t stream, ffi::Buffer<ffi::F32> th0, ffi::Buffer<ffi::F32> th1,
                                    ffi::Buffer<ffi::F32> vel, ffi::Buffer<ffi::F32> xs,
                                    ffi::Buffer<ffi::F32> ys, ffi::Buffer<ffi::F32> bw,
                                    ffi::Buffer<ffi::U32> seed, ffi::Buffer<ffi::F32> sc,
                                    ffi::Buffer<ffi::S32> cnt, ffi::ResultBuffer<ffi::F32> o0,
                                    ffi::ResultBuffer<ffi::F32> o1, ffi::ResultBuffer<ffi::F32> ov) {
  const int64_t chains = cnt.element_count();
  if (chains == 0) return ffi::Error::Success();
  if (th0.element_count() != chains * D || th1.element_count() != chains * D || vel.element_count() != chains * D)
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "state: chains x parameters expected");
  const int64_t bc = bw.element_count() / chains;
  const int64_t u = bc < 1 ? 0 : xs.element_count() / (chains * bc * IN);
  if (bc < 1 || bc > RP || u < 1 || bw.element_count() != chains * bc || seed.element_count() != chains * 3 ||
      xs.element_count() != chains * u * bc * IN || ys.element_count() != chains * u * bc * OUT ||
      sc.element_count() != chains * 4)
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "rows, weights, seeds or scalars: unexpected sizes");
  if (o0->typed_data() != th0.typed_data() || o1->typed_data() != th1.typed_data() ||
      ov->typed_data() != vel.typed_data())
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "the state must be aliased to the outputs");
  static bool configured = false;
#ifndef SARAH_TILE2
  static bool configured2 = false;
  if (use_cluster(chains))
    return launch(sarah_mlp_steps_cluster, configured2, chains, 2, stream, o0->typed_data(), o1->typed_data(),
                  ov->typed_data(), xs.typed_data(), ys.typed_data(), bw.typed_data(), seed.typed_data(),
                  sc.typed_data(), cnt.typed_data(), (int)u, (int)bc);
#endif
  return launch(sarah_mlp_steps, configured, chains, 1, stream, o0->typed_data(), o1->typed_data(), ov->typed_data(),
                xs.typed_data(), ys.typed_data(), bw.typed_data(), seed.typed_data(), sc.typed_data(),
                cnt.typed_data(), (int)u, (int)bc);
}

// Command-buffer compatible: XLA can capture the call with the loop around it (a CUDA graph), so the
// loop's launches and its condition's copy to the host go.
XLA_FFI_DEFINE_HANDLER_SYMBOL(SarahMlpSteps, SarahMlpStepsImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::PlatformStream<cudaStream_t>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::U32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>(),
                              {ffi::Traits::kCmdBufferCompatible});  // one kernel launch: capturable in a CUDA graph

static ffi::Error SarahMlpGradImpl(cudaStream_t stream, ffi::Buffer<ffi::F32> th, ffi::Buffer<ffi::F32> xs,
                                   ffi::Buffer<ffi::F32> ys, ffi::Buffer<ffi::F32> bw,
                                   ffi::Buffer<ffi::F32> inv_var, ffi::ResultBuffer<ffi::F32> grad) {
  const int64_t chains = inv_var.element_count();
  if (chains == 0) return ffi::Error::Success();
  const int64_t n = bw.element_count() / chains;
  if (th.element_count() != chains * D || grad->element_count() != chains * D || n < 1 ||
      bw.element_count() != chains * n || xs.element_count() != chains * n * IN ||
      ys.element_count() != chains * n * OUT)
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "point, rows, weights or 1/std^2: unexpected sizes");
  static bool configured = false;
  return launch(sarah_mlp_grad, configured, chains, 1, stream, th.typed_data(), grad->typed_data(), xs.typed_data(),
                ys.typed_data(), bw.typed_data(), inv_var.typed_data(), (int)((n + RP - 1) / RP), (int)n);
}

XLA_FFI_DEFINE_HANDLER_SYMBOL(SarahMlpGrad, SarahMlpGradImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::PlatformStream<cudaStream_t>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>(),
                              {ffi::Traits::kCmdBufferCompatible});
