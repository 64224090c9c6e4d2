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
// the activations and the update on the CUDA cores. The chain's state stays in global memory (L2 at these sizes):
// two parameter slots used in turn (the new iterate overwrites the previous one), and v. The rows of
// every step's minibatch, their weights and the Gaussian noise are the caller's (XLA's, drawn with the
// keys of the XLA step). Registered with XLA as an FFI custom call (cuda_sarah.py builds and calls it).
//
// Compile-time sizes: IN_DIM (at most 15), OUT_DIM (at most 8) and ROWS, the minibatch cap padded to a
// multiple of 16 (at most 128).

#include <cstdint>
#include <cuda_runtime.h>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

#ifndef IN_DIM
#define IN_DIM 8
#endif
#ifndef OUT_DIM
#define OUT_DIM 4
#endif
#ifndef ROWS
#define ROWS 80
#endif

constexpr int IN = IN_DIM, OUT = OUT_DIM, H = 128, RP = ROWS;
constexpr int NT = 256;   // threads: 8 warps
constexpr int LD = 136;   // row stride (floats) of the [RP][H] activations in shared memory
constexpr int LDW = 132;  // row stride of W2 [H][H] in shared memory
constexpr int XK = 16;    // the first layer's padded inputs: IN, a column of ones (its bias), zeros
constexpr int YK = 8;     // the last layer's padded outputs
constexpr int OW1 = 0, OB1 = IN * H, OW2 = OB1 + H, OB2 = OW2 + H * H, OW3 = OB2 + H, OB3 = OW3 + H * OUT;
constexpr int D = OB3 + OUT;  // parameters
static_assert(RP % 16 == 0 && RP <= 128, "ROWS: a multiple of 16, at most 128");
static_assert(IN < XK && OUT <= YK, "IN_DIM at most 15, OUT_DIM at most 8");
static_assert(NT == 2 * H, "two threads a hidden unit");

struct Smem {
  float w2[H * LDW];
  float a1[RP * LD];  // H1, then dZ1
  float a2[RP * LD];  // H2, then dZ2
  float w1[XK * H];   // W1 [IN][H], then b1, then zeros
  float b2[H];
  float w3[H * YK];   // W3 [H][OUT] padded with zero columns
  float b3[YK];
  float x[RP * XK];   // the rows' inputs, a one, zeros
  float y[RP * YK];
  float dy[RP * YK];
  float wr[RP];
};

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

// tanh on the special function unit (relative error about 2^-11, the order of TF32's rounding)
__device__ __forceinline__ float fast_tanh(float x) {
  float y;
  asm("tanh.approx.f32 %0, %1;" : "=f"(y) : "f"(x));
  return y;
}

__device__ __forceinline__ void copy16(float* dst_smem, const float* src) {
  const unsigned addr = static_cast<unsigned>(__cvta_generic_to_shared(dst_smem));
  asm volatile("cp.async.cg.shared.global [%0], [%1], 16;\n" ::"r"(addr), "l"(src));
}

// Two entries of a k-block: logical k = t and t + 4 are the physical k = 2t and 2t + 1 (a permutation of
// the sum's terms, the same for both operands), one 8-byte load where k is the contiguous axis.
template <int SK>
__device__ __forceinline__ void pair(const float* p, uint32_t& lo, uint32_t& hi) {
  if constexpr (SK == 1) {
    const float2 v = *reinterpret_cast<const float2*>(p);
    lo = tf32(v.x);
    hi = tf32(v.y);
  } else {
    lo = tf32(p[0]);
    hi = tf32(p[SK]);
  }
}

// acc[MT][NTL][4] += A[m][k] B[k][n] over k in [0, K), for the warp's MT m-tiles from row m0 and NTL
// n-tiles from column n0; A(m, k) = A_[m * SAM + k * SAK], B(k, n) = B_[k * SBK + n * SBN].
template <int MT, int NTL, int K, int SAM, int SAK, int SBK, int SBN>
__device__ __forceinline__ void warp_gemm(float (&acc)[MT][NTL][4], const float* A_, const float* B_, int m0,
                                          int n0, int lane) {
  const int g = lane >> 2, t = lane & 3;
#pragma unroll 2
  for (int k0 = 0; k0 < K; k0 += 8) {
    uint32_t a[MT][4], b[NTL][2];
    const int k = k0 + 2 * t;
#pragma unroll
    for (int i = 0; i < MT; ++i) {
      const int r = m0 + 16 * i + g;
      pair<SAK>(A_ + r * SAM + k * SAK, a[i][0], a[i][2]);
      pair<SAK>(A_ + (r + 8) * SAM + k * SAK, a[i][1], a[i][3]);
    }
#pragma unroll
    for (int j = 0; j < NTL; ++j) pair<SBK>(B_ + k * SBK + (n0 + 8 * j + g) * SBN, b[j][0], b[j][1]);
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

__global__ void __launch_bounds__(NT, 1)
    sarah_mlp_steps(float* __restrict__ th0, float* __restrict__ th1, float* __restrict__ vel,
                    const float* __restrict__ xs, const float* __restrict__ ys, const float* __restrict__ bw,
                    const float* __restrict__ eps, const float* __restrict__ sc, const int32_t* __restrict__ cnt,
                    int U, int BC) {
  extern __shared__ __align__(16) unsigned char smem_raw[];
  Smem& s = *reinterpret_cast<Smem*>(smem_raw);
  const int c = blockIdx.x, tid = threadIdx.x, warp = tid >> 5, lane = tid & 31;
  const int g = lane >> 2, t = lane & 3;
  th0 += (size_t)c * D;
  th1 += (size_t)c * D;
  vel += (size_t)c * D;
  const float eta = sc[4 * c], noise_scale = sc[4 * c + 1], inv_var = sc[4 * c + 2], prior_pull = sc[4 * c + 3];
  const int steps = min(cnt[c], U);
  for (int r = tid; r < RP; r += NT) s.wr[r] = r < BC ? bw[(size_t)c * BC + r] : 0.f;
  for (int e = tid; e < XK * H; e += NT) s.w1[e] = 0.f;
  for (int e = tid; e < H * YK; e += NT) s.w3[e] = 0.f;
  for (int e = tid; e < YK; e += NT) s.b3[e] = 0.f;

  for (int step = 0; step < steps; ++step) {
    float* cur = (step & 1) ? th1 : th0;
    float* prv = (step & 1) ? th0 : th1;
    const float* xrow = xs + ((size_t)c * U + step) * BC * IN;
    const float* yrow = ys + ((size_t)c * U + step) * BC * OUT;
    // the gradient of the two points' difference: W2 (warp: rows 32 (warp >> 1).., columns 64 (warp & 1)..),
    // W1 with b1 as its row IN (warp: columns 16 warp..), W3 (warp: rows 16 warp..), b2 (threads >= H),
    // b3 (the last warp's lanes < 8)
    float gw2[2][8][4], gw1[1][2][4], gw3[1][1][4], gb2 = 0.f, gb3 = 0.f;
    zero(gw2);
    zero(gw1);
    zero(gw3);

    for (int p = 0; p < 2; ++p) {
      const float* P = p ? prv : cur;
      const float sgn = p ? -1.f : 1.f;
      __syncthreads();  // the last users of shared memory are done
      // LOAD the point's weights and (first point) the step's rows
      if ((reinterpret_cast<uintptr_t>(P + OW2) & 15) == 0) {
#pragma unroll
        for (int e = tid; e < H * H / 4; e += NT) copy16(&s.w2[(e / (H / 4)) * LDW + 4 * (e % (H / 4))], P + OW2 + 4 * e);
      } else {  // a chain's parameters start off 16 bytes (D not a multiple of 4)
        for (int e = tid; e < H * H; e += NT) s.w2[(e / H) * LDW + e % H] = P[OW2 + e];
      }
      for (int e = tid; e < (IN + 1) * H; e += NT) s.w1[e] = P[OW1 + e];  // W1, then b1 (row IN)
      for (int e = tid; e < H; e += NT) s.b2[e] = P[OB2 + e];
      for (int e = tid; e < H * OUT; e += NT) s.w3[(e / OUT) * YK + e % OUT] = P[OW3 + e];
      if (tid < OUT) s.b3[tid] = P[OB3 + tid];
      asm volatile("cp.async.wait_all;\n" ::);
      if (p == 0) {
        for (int e = tid; e < RP * XK; e += NT) {
          const int r = e / XK, i = e % XK;
          s.x[e] = i < IN ? (r < BC ? xrow[r * IN + i] : 0.f) : (i == IN ? 1.f : 0.f);
        }
        for (int e = tid; e < RP * YK; e += NT) {
          const int r = e / YK, j = e % YK;
          s.y[e] = (j < OUT && r < BC) ? yrow[r * OUT + j] : 0.f;
        }
      }
      __syncthreads();
      // LAYER 1: H1 = tanh([X 1] [W1; b1]); warp: all rows, columns 16 warp..
      {
        float acc[RP / 16][2][4];
        zero(acc);
        warp_gemm<RP / 16, 2, XK, XK, 1, H, 1>(acc, s.x, s.w1, 0, 16 * warp, lane);
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < 2; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q)
              s.a1[TILE_ROW(i, q) * LD + 16 * warp + TILE_COL(j, q)] = fast_tanh(acc[i][j][q]);
      }
      __syncthreads();
      // LAYER 2: H2 = tanh(H1 W2 + b2)
      {
        float acc[RP / 16][2][4];
        zero(acc);
        warp_gemm<RP / 16, 2, H, LD, 1, LDW, 1>(acc, s.a1, s.w2, 0, 16 * warp, lane);
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < 2; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q) {
              const int col = 16 * warp + TILE_COL(j, q);
              s.a2[TILE_ROW(i, q) * LD + col] = fast_tanh(acc[i][j][q] + s.b2[col]);
            }
      }
      __syncthreads();
      // LAYER 3 and the output error dy = sign w_r (y - mean) / std^2; warp: rows 16 warp..
      if (warp < RP / 16) {
        float acc[1][1][4];
        zero(acc);
        warp_gemm<1, 1, H, LD, 1, YK, 1>(acc, s.a2, s.w3, 16 * warp, 0, lane);
#pragma unroll
        for (int q = 0; q < 4; ++q) {
          const int r = 16 * warp + TILE_ROW(0, q), j = TILE_COL(0, q);
          s.dy[r * YK + j] = sgn * s.wr[r] * inv_var * (s.y[r * YK + j] - acc[0][0][q] - s.b3[j]);
        }
      }
      __syncthreads();
      // the last layer's gradients: W3 += H2^T dy (warp: rows 16 warp..), b3 (the last warp)
      warp_gemm<1, 1, RP, 1, LD, YK, 1>(gw3, s.a2, s.dy, 16 * warp, 0, lane);
      if (warp == NT / 32 - 1) {
        float acc = 0.f;
        for (int r = lane >> 3; r < RP; r += 4) acc += s.dy[r * YK + (lane & 7)];
        acc += __shfl_xor_sync(0xffffffffu, acc, 8);
        acc += __shfl_xor_sync(0xffffffffu, acc, 16);
        gb3 += acc;
      }
      __syncthreads();
      // dZ2 = (dy W3^T) * (1 - H2^2), in place of H2
      {
        float acc[RP / 16][2][4];
        zero(acc);
        warp_gemm<RP / 16, 2, YK, YK, 1, 1, YK>(acc, s.dy, s.w3, 0, 16 * warp, lane);
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < 2; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q) {
              float& h2 = s.a2[TILE_ROW(i, q) * LD + 16 * warp + TILE_COL(j, q)];
              h2 = acc[i][j][q] * (1.f - h2 * h2);
            }
      }
      __syncthreads();
      // b2's gradient (threads >= H); W2's: gW2[k][n] += sum_r H1[r][k] dZ2[r][n]
      if (tid >= H) {
        float acc = 0.f;
        for (int r = 0; r < RP; ++r) acc += s.a2[r * LD + tid - H];
        gb2 += acc;
      }
      warp_gemm<2, 8, RP, 1, LD, LD, 1>(gw2, s.a1, s.a2, 32 * (warp >> 1), 64 * (warp & 1), lane);
      // BACKWARD through W2: dZ1 = (dZ2 W2^T) * (1 - H1^2), in place of H1
      {
        float acc[RP / 16][2][4];
        zero(acc);
        warp_gemm<RP / 16, 2, H, LD, 1, 1, LDW>(acc, s.a2, s.w2, 0, 16 * warp, lane);
        __syncthreads();  // every warp's reads of H1 (the W2 gradient) are done
#pragma unroll
        for (int i = 0; i < RP / 16; ++i)
#pragma unroll
          for (int j = 0; j < 2; ++j)
#pragma unroll
            for (int q = 0; q < 4; ++q) {
              float& h1 = s.a1[TILE_ROW(i, q) * LD + 16 * warp + TILE_COL(j, q)];
              h1 = acc[i][j][q] * (1.f - h1 * h1);
            }
      }
      __syncthreads();
      // the first layer's gradients, b1's as the row of ones: [W1; b1] += [X 1]^T dZ1
      warp_gemm<1, 2, RP, 1, XK, LD, 1>(gw1, s.x, s.a1, 0, 16 * warp, lane);
    }

    // UPDATE: every parameter once, by the thread that holds its gradient; the new iterate goes into
    // the previous one's slot.
    const float* e_step = eps + ((size_t)c * U + step) * D;
    // W2 in chunks of 4 tiles: all of a chunk's loads first (cur and prv alternate between the slots,
    // so the compiler cannot move a load above an earlier store), then its arithmetic and stores
#pragma unroll
    for (int i = 0; i < 2; ++i)
#pragma unroll
      for (int j0 = 0; j0 < 8; j0 += 4) {
        float2 th[4][2], pr[4][2], ve[4][2], no[4][2];
#pragma unroll
        for (int j = 0; j < 4; ++j)
#pragma unroll
          for (int h = 0; h < 2; ++h) {
            const int k = 32 * (warp >> 1) + TILE_ROW(i, 2 * h), n = 64 * (warp & 1) + TILE_COL(j0 + j, 0);
            const int at = OW2 + k * H + n;
            th[j][h] = *reinterpret_cast<const float2*>(cur + at);
            pr[j][h] = *reinterpret_cast<const float2*>(prv + at);
            ve[j][h] = *reinterpret_cast<const float2*>(vel + at);
            no[j][h] = *reinterpret_cast<const float2*>(e_step + at);
          }
#pragma unroll
        for (int j = 0; j < 4; ++j)
#pragma unroll
          for (int h = 0; h < 2; ++h) {
            const int k = 32 * (warp >> 1) + TILE_ROW(i, 2 * h), n = 64 * (warp & 1) + TILE_COL(j0 + j, 0);
            const int at = OW2 + k * H + n;
            float2 v, nw;
            v.x = ve[j][h].x - gw2[i][j0 + j][2 * h] + (th[j][h].x - pr[j][h].x) * prior_pull;
            v.y = ve[j][h].y - gw2[i][j0 + j][2 * h + 1] + (th[j][h].y - pr[j][h].y) * prior_pull;
            nw.x = th[j][h].x - eta * v.x + noise_scale * no[j][h].x;
            nw.y = th[j][h].y - eta * v.y + noise_scale * no[j][h].y;
            *reinterpret_cast<float2*>(vel + at) = v;
            *reinterpret_cast<float2*>(prv + at) = nw;
          }
      }
    // the thin layers' and the biases' entries (at most 14 a thread): loads first, then stores
    constexpr int NS = 14;
    int at[NS];
    float gr[NS];
#pragma unroll
    for (int j = 0; j < 2; ++j)
#pragma unroll
      for (int q = 0; q < 4; ++q) {
        const int i = TILE_ROW(0, q), h = 16 * warp + TILE_COL(j, q);
        at[4 * j + q] = i <= IN ? OW1 + i * H + h : -1;  // row IN: b1 (OB1 = OW1 + IN H)
        gr[4 * j + q] = gw1[0][j][q];
      }
#pragma unroll
    for (int q = 0; q < 4; ++q) {
      const int h = 16 * warp + TILE_ROW(0, q), j = TILE_COL(0, q);
      at[8 + q] = j < OUT ? OW3 + h * OUT + j : -1;
      gr[8 + q] = gw3[0][0][q];
    }
    at[12] = tid >= H ? OB2 + tid - H : -1;
    gr[12] = gb2;
    at[13] = (warp == NT / 32 - 1 && lane < OUT) ? OB3 + lane : -1;
    gr[13] = gb3;
    float th[NS], pr[NS], ve[NS], no[NS];
#pragma unroll
    for (int q = 0; q < NS; ++q)
      if (at[q] >= 0) {
        th[q] = cur[at[q]];
        pr[q] = prv[at[q]];
        ve[q] = vel[at[q]];
        no[q] = e_step[at[q]];
      }
#pragma unroll
    for (int q = 0; q < NS; ++q)
      if (at[q] >= 0) {
        const float v = ve[q] - gr[q] + (th[q] - pr[q]) * prior_pull;
        vel[at[q]] = v;
        prv[at[q]] = th[q] - eta * v + noise_scale * no[q];
      }
    __syncthreads();  // the new iterate is visible to the whole block before the next step reads it
  }
}

static ffi::Error SarahMlpStepsImpl(cudaStream_t stream, ffi::Buffer<ffi::F32> th0, ffi::Buffer<ffi::F32> th1,
                                    ffi::Buffer<ffi::F32> vel, ffi::Buffer<ffi::F32> xs,
                                    ffi::Buffer<ffi::F32> ys, ffi::Buffer<ffi::F32> bw,
                                    ffi::Buffer<ffi::F32> eps, ffi::Buffer<ffi::F32> sc,
                                    ffi::Buffer<ffi::S32> cnt, ffi::ResultBuffer<ffi::F32> o0,
                                    ffi::ResultBuffer<ffi::F32> o1, ffi::ResultBuffer<ffi::F32> ov) {
  const int64_t chains = cnt.element_count();
  if (chains == 0) return ffi::Error::Success();
  if (th0.element_count() != chains * D || th1.element_count() != chains * D || vel.element_count() != chains * D)
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "state: chains x parameters expected");
  const int64_t bc = bw.element_count() / chains;
  const int64_t u = eps.element_count() / (chains * D);
  if (bc < 1 || bc > RP || bw.element_count() != chains * bc || eps.element_count() != chains * u * D ||
      xs.element_count() != chains * u * bc * IN || ys.element_count() != chains * u * bc * OUT ||
      sc.element_count() != chains * 4)
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "rows, weights, noise or scalars: unexpected sizes");
  if (o0->typed_data() != th0.typed_data() || o1->typed_data() != th1.typed_data() ||
      ov->typed_data() != vel.typed_data())
    return ffi::Error(ffi::ErrorCode::kInvalidArgument, "the state must be aliased to the outputs");
  static bool configured = false;
  if (!configured) {
    cudaFuncSetAttribute(sarah_mlp_steps, cudaFuncAttributeMaxDynamicSharedMemorySize, (int)sizeof(Smem));
    configured = true;
  }
  sarah_mlp_steps<<<(unsigned)chains, NT, sizeof(Smem), stream>>>(
      o0->typed_data(), o1->typed_data(), ov->typed_data(), xs.typed_data(), ys.typed_data(), bw.typed_data(),
      eps.typed_data(), sc.typed_data(), cnt.typed_data(), (int)u, (int)bc);
  const cudaError_t err = cudaGetLastError();
  if (err != cudaSuccess) return ffi::Error(ffi::ErrorCode::kInternal, cudaGetErrorString(err));
  return ffi::Error::Success();
}

XLA_FFI_DEFINE_HANDLER_SYMBOL(SarahMlpSteps, SarahMlpStepsImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::PlatformStream<cudaStream_t>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>());
