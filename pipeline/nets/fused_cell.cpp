// The peephole LSTM cell's element-wise maths as one fused pass, forward and backward, and whole
// recurrences (an encoder layer, the action decoder) with their loops over time in C++.
//
// Everything after the gate matrix products — bias, peepholes, sigmoids, tanh, state update and
// the validity mask — reads each value once and writes each result once, instead of the ~20
// separate tensor operations (and their autograd nodes) of the eager cell. The maths is that of
// pipeline/nets/peephole.py (TensorFlow LSTMCell(use_peepholes=True), gate order i, j, f, o);
// tests/nets/test_fused.py checks forward values and gradients against the eager cell.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <ATen/native/CPUBlas.h>
#if defined(__x86_64__) && __has_include(<fbgemm/Utils.h>)
#include <fbgemm/Utils.h>  // PyTorch's x86 builds carry FBGEMM and export its transposes
#define PVAE_FBGEMM_TRANSPOSE 1
#endif
#include <cmath>
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <initializer_list>
#include <string>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <vector>

namespace {

// exp as the Cephes polynomial (about 1 ulp), plain arithmetic so that gcc vectorises the loops;
// sigmoid and tanh are built on it.
inline float exp_(float x) {
  x = x < -87.3f ? -87.3f : (x > 88.3f ? 88.3f : x);  // compares, not fmin/fmax: they vectorise without fast-math
  const float n = std::floor(x * 1.44269504088896341f + 0.5f);
  const float r = x - n * 0.693359375f + n * 2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float y = p * r * r + r + 1.f;
  const int32_t bits = (static_cast<int32_t>(n) + 127) << 23;
  return y * __builtin_bit_cast(float, bits);
}
inline float sigmoid(float x) { return 1.f / (1.f + exp_(-x)); }
inline float tanh_(float x) { return 1.f - 2.f / (exp_(2.f * x) + 1.f); }

// a . b over n floats in an order written here, not chosen by the compiler: 8 partial sums, element k
// into sum k % 8, added pairwise at the end. A plain loop (or an OpenMP simd reduction) leaves the order
// to the compiler's vectoriser, and gcc and clang pick different ones. The 8 sums vectorise as they are.
inline float dot(const float* a, const float* b, int64_t n) {
  float part[8] = {0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f, 0.f};
  int64_t k = 0;
  for (; k + 8 <= n; k += 8)
    for (int l = 0; l < 8; ++l) part[l] += a[k + l] * b[k + l];
  for (int l = 0; k < n; ++k, ++l) part[l] += a[k] * b[k];
  return ((part[0] + part[4]) + (part[2] + part[6])) + ((part[1] + part[5]) + (part[3] + part[7]));
}

// An (E, n, K) float view whose rows are contiguous: members and rows may have any stride, so
// the steps of a time-major (E, S, n, K) tensor are used in place.
struct Rows {
  float* p; int64_t se, sr;
  explicit Rows(const at::Tensor& t) : p(t.data_ptr<float>()), se(t.stride(0)), sr(t.stride(1)) {
    TORCH_CHECK(t.dim() == 3 && t.stride(2) == 1, "fused cell: rows must be contiguous");
  }
  float* at(int64_t e, int64_t b) const { return p + e * se + b * sr; }
};

// One row's cell forward: gate pre-activations g (4H) plus the bias bi (4H) -> acts a (i, tanh j,
// f, o), tanh c, c, h. ``a`` may be ``g`` (each value is read before it is overwritten); ``pass``:
// a padded step, the state passes through unchanged.
inline void forward_row(int64_t H, const float* g, const float* bi, const float* cp, const float* hp, const float* pi,
                        float fb, bool pass, float* a, float* t, float* c, float* h) {
#pragma omp simd
  for (int64_t k = 0; k < H; ++k) {
    const float c0 = cp[k];
    const float i = sigmoid(g[k] + bi[k] + pi[k] * c0);
    const float j = tanh_(g[H + k] + bi[H + k]);
    const float f = sigmoid(g[2 * H + k] + bi[2 * H + k] + pi[H + k] * c0 + fb);
    const float c1 = f * c0 + i * j;
    const float o = sigmoid(g[3 * H + k] + bi[3 * H + k] + pi[2 * H + k] * c1);
    const float tanh_c = tanh_(c1);
    a[k] = i; a[H + k] = j; a[2 * H + k] = f; a[3 * H + k] = o;
    t[k] = tanh_c;
    c[k] = c1;
    h[k] = o * tanh_c;
  }
  if (pass) for (int64_t k = 0; k < H; ++k) { c[k] = cp[k]; h[k] = hp[k]; }
}

// The peephole (3H) and bias (4H) gradient partial sums: floats per hidden unit
constexpr int64_t kPartial = 7;

// One row's cell backward given dh, dc of its outputs: d_gates, dc_prev (``dco``, may be ``dc``)
// and, where ``dho`` is given (may be ``dh``), dh_prev's pass-through part (zero on a step that
// was computed); adds the peephole gradient to dp[0, 3H) and the bias gradient (d_gates) to
// dp[3H, 7H).
inline void backward_row(int64_t H, const float* dh, const float* dc, const float* a, const float* t, const float* cp,
                         const float* cn, const float* pi, bool pass, float* dg, float* dco, float* dho, float* dp) {
  if (pass) {  // the state passed through unchanged
    for (int64_t k = 0; k < 4 * H; ++k) dg[k] = 0.f;
    for (int64_t k = 0; k < H; ++k) { dco[k] = dc[k]; if (dho != nullptr) dho[k] = dh[k]; }
    return;
  }
#pragma omp simd
  for (int64_t k = 0; k < H; ++k) {
    const float i = a[k], j = a[H + k], f = a[2 * H + k], o = a[3 * H + k], tanh_c = t[k], c0 = cp[k];
    const float d_o = dh[k] * tanh_c * o * (1.f - o);
    const float d_c = dc[k] + dh[k] * o * (1.f - tanh_c * tanh_c) + d_o * pi[2 * H + k];
    const float d_i = d_c * j * i * (1.f - i);
    const float d_j = d_c * i * (1.f - j * j);
    const float d_f = d_c * c0 * f * (1.f - f);
    dg[k] = d_i; dg[H + k] = d_j; dg[2 * H + k] = d_f; dg[3 * H + k] = d_o;
    dco[k] = d_c * f + d_i * pi[k] + d_f * pi[H + k];
    dp[k] += d_i * c0; dp[H + k] += d_f * c0; dp[2 * H + k] += d_o * cn[k];
    dp[3 * H + k] += d_i; dp[4 * H + k] += d_j; dp[5 * H + k] += d_f; dp[6 * H + k] += d_o;
  }
  if (dho != nullptr) for (int64_t k = 0; k < H; ++k) dho[k] = 0.f;
}

// C (m x N, row stride ldc) = [C +] A (m x K, lda) B (K x N, ldb) on this thread: oneDNN's
// batch-reduce GEMM micro-kernel, called per block of rows from inside a parallel loop.
inline void product(int64_t m, int64_t N, int64_t K, const float* A, int64_t lda, const float* B, int64_t ldb,
                    float* C, int64_t ldc, bool add) {
#ifdef __AVX512F__
  at::native::cpublas::brgemm(m, N, K, lda, ldb, ldc, add, A, B, C, false);
#else
  // oneDNN's AVX2 kernel slows down past a K of about 64, so here each product is a sum of even chunks
  // of K of at most 64 (measured on a Zen 3 core: docs/notes/log.md); AVX-512 builds keep the one call.
  const int64_t chunks = (K + 63) / 64, kc = (K + chunks - 1) / chunks;
  for (int64_t k0 = 0; k0 < K; k0 += kc)
    at::native::cpublas::brgemm(m, N, std::min(kc, K - k0), lda, ldb, ldc, add || k0 > 0, A + k0, B + k0 * ldb, C,
                                false);
#endif
}

// Each member's rows in groups, for the partial sums of the peephole and bias gradients: each
// group's rows are summed apart and the groups added in order (add_partials), so those sums depend
// on n only: not on the thread count, nor on how the rows are split into blocks.
struct Groups {
  int64_t size, count;
  explicit Groups(int64_t n) {
    const int64_t wanted = 2 * ((n + 31) / 32);
    size = std::max<int64_t>(1, (n + wanted - 1) / wanted);
    count = (n + size - 1) / size;
  }
  int64_t of(int64_t row) const { return row / size; }  // a member's row -> its group
};

// The thread count the blocks are cut for, whatever the threads at hand: the weight gradients are
// summed per block (WeightGrads), so the blocks, like the groups, must not depend on the threads
// for the results not to. A fixed count, then; 2 gives 2-core machines one share each, and more
// threads share the same blocks out.
constexpr int64_t kBlockThreads = 2;

// Groups per block: the most, up to 4 (about 50 rows, whose state stays in L2), that still gives
// each of kBlockThreads its share of the E * blocks (an equal share, or at least 4 each). The
// per-step products run faster on more rows: 85.0 against 90.1 ms a step per model, ensemble of 4.
int64_t groups_per_block(int64_t E, int64_t groups) {
  for (int64_t per = 4; per > 1; per /= 2) {
    const int64_t tasks = E * ((groups + per - 1) / per);
    if (tasks >= kBlockThreads && (tasks % kBlockThreads == 0 || tasks >= 4 * kBlockThreads)) return per;
  }
  return 1;
}

// Each member's rows in blocks of whole groups: ``count`` blocks of ``size`` rows (the last may be
// shorter); a block's index is its first row / size.
struct Blocks {
  int64_t size, count;
  Blocks(int64_t E, int64_t n) {
    const Groups groups(n);
    const int64_t per = groups_per_block(E, groups.count);
    size = per * groups.size;
    count = (groups.count + per - 1) / per;
  }
};

// Each member's rows in Blocks. Rows never interact in a recurrence, so a block runs all its steps
// (product and cell) on one thread with its state in cache, and one parallel loop covers the layer.
// Results do not depend on the threads (each row's products and cell maths are the same, and the
// partial sums are per group or per block).
template <typename Body>
void for_row_blocks(int64_t E, int64_t n, const Body& body) {
  const Blocks blocks(E, n);
  at::parallel_for(0, E * blocks.count, 1, [&](int64_t begin, int64_t end) {
    for (int64_t task = begin; task < end; ++task) {
      const int64_t e = task / blocks.count, first = (task % blocks.count) * blocks.size;
      body(e, first, std::min(n, first + blocks.size));
    }
  });
}

// The peephole (3H) and bias (4H) gradients that backward_row sums row by row, kept apart per group
// (7H floats each) and added in group order, so the sums do not depend on the threads.
struct ParamGrads { at::Tensor peep, bias; };  // (E, 3, H), (E, 4H)
ParamGrads add_partials(const float* partial, int64_t E, int64_t groups_per_member, int64_t H,
                        const at::TensorOptions& options) {
  auto sums = at::zeros({E, kPartial * H}, options);
  float* out = sums.data_ptr<float>();
  for (int64_t group = 0; group < E * groups_per_member; ++group) {
    float* member = out + (group / groups_per_member) * kPartial * H; const float* part = partial + group * kPartial * H;
    for (int64_t k = 0; k < kPartial * H; ++k) member[k] += part[k];
  }
  return {sums.narrow(1, 0, 3 * H).reshape({E, 3, H}), sums.narrow(1, 3 * H, 4 * H).contiguous()};
}

// unconditional loads vectorise: a cell without peepholes peeps through zeros
at::Tensor peepholes(const at::Tensor& peep, int64_t E, int64_t H, const at::TensorOptions& options) {
  return peep.numel() > 0 ? peep.contiguous() : at::zeros({E, 3, H}, options);
}

const float* data_or_null(const at::Tensor& t) { return t.numel() > 0 ? t.data_ptr<float>() : nullptr; }

// bfloat16 bits with round-to-nearest-even, as PyTorch rounds (finite values: the cell's are);
// plain integer arithmetic, so that gcc vectorises the loops over rows
inline uint16_t bf16_bits(float x) {
  const uint32_t u = __builtin_bit_cast(uint32_t, x);
  return static_cast<uint16_t>((u + 0x7FFFu + ((u >> 16) & 1u)) >> 16);
}
inline at::BFloat16 to_bf16(float x) { return at::BFloat16(bf16_bits(x), at::BFloat16::from_bits()); }

// m rows of K floats (row stride lda) as bfloat16 bits, K padded with zeros to Kp
inline void rows_to_bf16(int64_t m, int64_t K, int64_t Kp, const float* A, int64_t lda, uint16_t* out) {
  for (int64_t b = 0; b < m; ++b) {
    const float* a = A + b * lda; uint16_t* o = out + b * Kp;
#pragma omp simd
    for (int64_t k = 0; k < K; ++k) o[k] = bf16_bits(a[k]);
    for (int64_t k = K; k < Kp; ++k) o[k] = 0;
  }
}

// Whether oneDNN's bfloat16 brgemm runs here (AMX, or AVX-512 BF16); checked once.
// PVAE_BF16_KERNEL=0 turns it off (the tests check the float32 path that replaces it).
bool bf16_kernel() {
  static const bool works = [] {
    const char* off = std::getenv("PVAE_BF16_KERNEL");
    if (off != nullptr && std::string(off) == "0") return false;
    try {
      const at::BFloat16 a[2] = {to_bf16(1.f), to_bf16(2.f)}, b[2] = {to_bf16(3.f), to_bf16(4.f)};  // (1 x 2) (2 x 1)
      float c = 0.f;
      at::native::cpublas::brgemm(1, 1, 2, 2, 1, 1, false, a, b, &c, true);
      at::native::cpublas::brgemm_release(true);
      return c == 11.f;
    } catch (const std::exception&) {
      return false;
    }
  }();
  return works;
}

// A task's rounded copy of the left-hand rows: bfloat16 bits for oneDNN, or their float32 values
struct Scratch {
  std::vector<uint16_t> bits;
  std::vector<float> values;
};

// One weight (E, K, N) of a recurrence, whose rows are contiguous (e.g. a row slice of a larger
// weight), as the per-block products' right-hand side. In float32 it is used in place. With
// ``bf16`` both sides of every product are rounded to bfloat16 and the products summed in float32:
// on oneDNN's bfloat16 kernel (AMX) from a copy of the weight in its VNNI layout (K/2, N, 2), K
// padded to even; where that kernel does not run, from bfloat16-rounded float32 copies (the same
// inputs, slower).
struct Weight {
  const float* p; int64_t se, ld, K, N;
  bool bf16, vnni;
  at::Tensor packed;  // (E, Kp/2, N, 2) bfloat16, or (E, K, N) float32 of bfloat16 values
  Weight(const at::Tensor& w, bool bf16_)
      : p(w.data_ptr<float>()), se(w.stride(0)), ld(w.stride(1)), K(w.size(1)), N(w.size(2)), bf16(bf16_),
        vnni(bf16_ && bf16_kernel()) {
    TORCH_CHECK(w.dim() == 3 && w.stride(2) == 1, "fused recurrence: weight rows must be contiguous");
    if (vnni) {
      auto b = w.to(at::kBFloat16).contiguous();
      if (K % 2) b = at::constant_pad_nd(b, {0, 0, 0, 1});
      packed = b.view({w.size(0), (K + 1) / 2, 2, N}).transpose(2, 3).contiguous();
    } else if (bf16) {
      packed = w.to(at::kBFloat16).to(at::kFloat).contiguous();
    }
  }
  int64_t padded() const { return vnni ? K + K % 2 : K; }
  // C (m x N, ldc) = [C +] A (m x K, lda) W_e on this thread; ``scratch`` holds A's rounded copy
  void apply(int64_t e, int64_t m, const float* A, int64_t lda, float* C, int64_t ldc, bool add,
             Scratch& scratch) const {
    if (!bf16) return product(m, N, K, A, lda, p + e * se, ld, C, ldc, add);
    if (vnni) {
      const int64_t Kp = padded();
      scratch.bits.resize(std::max<size_t>(scratch.bits.size(), m * Kp));
      rows_to_bf16(m, K, Kp, A, lda, scratch.bits.data());
      at::native::cpublas::brgemm(m, N, Kp, Kp, N, ldc, add,
                                  reinterpret_cast<const at::BFloat16*>(scratch.bits.data()),
                                  packed.data_ptr<at::BFloat16>() + e * (Kp / 2) * N * 2, C, true);
    } else {
      scratch.values.resize(std::max<size_t>(scratch.values.size(), m * K));
      float* a = scratch.values.data();
      for (int64_t b = 0; b < m; ++b)
#pragma omp simd
        for (int64_t k = 0; k < K; ++k) a[b * K + k] = __builtin_bit_cast(float, uint32_t{bf16_bits(A[b * lda + k])} << 16);
      product(m, N, K, a, K, packed.data_ptr<float>() + e * K * N, N, C, ldc, add);
    }
  }
};

// ``width`` floats of each of a block's rows, the rows ``ld`` apart: one part of a step's inputs
struct Part { const float* p; int64_t ld, width; };

// A step's inputs [x(t), h(t-1)] of a block, in two or three Parts: forward gathers them for the
// step's product, float32 backward transposes them again for the weight's gradient
struct StepInputs {
  Part parts[3]; int count = 0;
  StepInputs(std::initializer_list<Part> list) { for (const Part& part : list) parts[count++] = part; }
  const Part* begin() const { return parts; }
  const Part* end() const { return parts + count; }
  const float* h_prev() const { return parts[count - 1].p; }  // h(t-1), always the last part
};

// The step's inputs (m x width) gathered from their parts, for its product
inline void gather_rows(int64_t m, const StepInputs& parts, float* x, int64_t width) {
  for (int64_t b = 0; b < m; ++b) {
    float* row = x + b * width;
    for (const Part& part : parts) row = std::copy_n(part.p + b * part.ld, part.width, row);
  }
}

// src (m x width, rows ld apart) -> dst (width x m, contiguous): FBGEMM's vectorised transpose where
// PyTorch has it (a third of the scalar loop's time, which was about 3 ms of a step per model)
inline void transpose(int64_t m, int64_t width, const float* src, int64_t ld, float* dst) {
#ifdef PVAE_FBGEMM_TRANSPOSE
  fbgemm::transpose_simd<float>(m, width, src, ld, dst, m);
#else
  for (int64_t b = 0; b < m; ++b)
    for (int64_t i = 0; i < width; ++i) dst[i * m + b] = src[b * ld + i];
#endif
}

// A float32 weight's gradient summed inside a backward loop: each block adds, step by step, the
// product xs(t)^T d_gates(t) of its rows to its own sum (E, blocks, width, 4H), so the gate
// gradients stay in the block's cache instead of going to memory for one product over all steps
// afterwards; total() adds the blocks' sums in block order. Not ``used`` with bfloat16 products,
// which keep that product over all steps, on oneDNN's bfloat16 kernel.
struct WeightGrads {
  Blocks blocks; int64_t width, G;
  at::Tensor sums;
  WeightGrads(int64_t E, int64_t n, int64_t width_, int64_t G_, const at::TensorOptions& options, bool used)
      : blocks(E, n), width(width_), G(G_),
        sums(used ? at::empty({E, blocks.count, width_, G_}, options) : at::Tensor()) {}
  // the block of member e from row ``first`` adds xs^T dg (m x G), xs (m x width) being the step's
  // inputs [x(t), h(t-1)] in ``parts``; ``xs_t`` is the block's scratch for xs^T (brgemm takes no
  // transposed operand)
  void add(int64_t e, int64_t first, int64_t m, const StepInputs& parts, const float* dg,
           bool first_step, std::vector<float>& xs_t) const {
    xs_t.resize(std::max<size_t>(xs_t.size(), m * width));
    int64_t column = 0;
    for (const Part& part : parts) {
      transpose(m, part.width, part.p, part.ld, xs_t.data() + column * m);
      column += part.width;
    }
    float* sum = sums.data_ptr<float>() + (e * blocks.count + first / blocks.size) * width * G;
    product(width, G, m, xs_t.data(), m, dg, G, sum, G, !first_step);
  }
  at::Tensor total() const {
    auto out = sums.select(1, 0).clone();
    for (int64_t k = 1; k < blocks.count; ++k) out.add_(sums.select(1, k));
    return out;
  }
};

// (E, S, n, ·) of the step before: x0 (E, n, ·) at step 0, then xs(0) .. xs(S - 2)
at::Tensor previous(const at::Tensor& x0, const at::Tensor& xs) {
  return at::cat({x0.unsqueeze(1), xs.narrow(1, 0, xs.size(1) - 1)}, 1);
}

// brgemm's bfloat16 kernel holds AMX tile state on each thread that used it
inline void release_tiles(bool bf16) { if (bf16 && bf16_kernel()) at::native::cpublas::brgemm_release(true); }

}  // namespace

// One step. gates (E, B, 4H): pre-activations incl. bias; c_prev, h_prev (E, B, H); peep (E, 3, H)
// or empty; valid (E, B) float or empty. Returns h, c, acts (i, tanh j, f, o; (E, B, 4H)) and tanh(c).
std::vector<at::Tensor> cell_forward(at::Tensor gates, at::Tensor c_prev, at::Tensor h_prev, at::Tensor peep,
                                     double forget_bias, at::Tensor valid) {
  gates = gates.contiguous(); c_prev = c_prev.contiguous(); h_prev = h_prev.contiguous();
  const int64_t E = gates.size(0), B = gates.size(1), H = c_prev.size(2);
  auto h = at::empty_like(c_prev), c = at::empty_like(c_prev), tc = at::empty_like(c_prev);
  auto acts = at::empty_like(gates);
  if (valid.numel() > 0) valid = valid.contiguous();
  peep = peepholes(peep, E, H, gates.options());
  const auto zero_bias = at::zeros({4 * H}, gates.options());  // the gates hold their bias
  const float* v = data_or_null(valid); const float* p = peep.data_ptr<float>(); const float* z = zero_bias.data_ptr<float>();
  const Rows g(gates), cp(c_prev), hp(h_prev), a(acts), t(tc), cr(c), hr(h);
  at::parallel_for(0, E * B, 8, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const int64_t e = r / B, b = r % B;
      forward_row(H, g.at(e, b), z, cp.at(e, b), hp.at(e, b), p + e * 3 * H, static_cast<float>(forget_bias),
                  v != nullptr && v[r] == 0.f, a.at(e, b), t.at(e, b), cr.at(e, b), hr.at(e, b));
    }
  });
  return {h, c, acts, tc};
}

// Gradients of cell_forward given dh, dc (E, B, H) of its outputs. Returns d_gates (E, B, 4H),
// dc_prev, dh_prev (E, B, H: only the masked pass-through; the recurrent product is the caller's)
// and d_peep (E, 3, H).
std::vector<at::Tensor> cell_backward(at::Tensor dh, at::Tensor dc, at::Tensor acts, at::Tensor tc,
                                      at::Tensor c_prev, at::Tensor c_new, at::Tensor peep, at::Tensor valid) {
  dh = dh.contiguous(); dc = dc.contiguous(); acts = acts.contiguous(); tc = tc.contiguous();
  c_prev = c_prev.contiguous(); c_new = c_new.contiguous();  // e.g. chunks of a decoder's initial state
  if (valid.numel() > 0) valid = valid.contiguous();
  const int64_t E = acts.size(0), B = acts.size(1), H = c_prev.size(2);
  auto d_gates = at::empty_like(acts), dc_prev = at::empty_like(c_prev), dh_prev = at::empty_like(c_prev);
  peep = peepholes(peep, E, H, acts.options());
  const float* v = data_or_null(valid); const float* p = peep.data_ptr<float>();
  const Rows dhr(dh), dcr(dc), a(acts), t(tc), cp(c_prev), cn(c_new), dg(d_gates), dco(dc_prev), dho(dh_prev);
  const Groups groups(B);
  std::vector<float> partial(E * groups.count * kPartial * H, 0.f);
  for_row_blocks(E, B, [&](int64_t e, int64_t first, int64_t last) {
    for (int64_t b = first; b < last; ++b)
      backward_row(H, dhr.at(e, b), dcr.at(e, b), a.at(e, b), t.at(e, b), cp.at(e, b), cn.at(e, b), p + e * 3 * H,
                   v != nullptr && v[e * B + b] == 0.f, dg.at(e, b), dco.at(e, b), dho.at(e, b),
                   partial.data() + (e * groups.count + groups.of(b)) * kPartial * H);
  });
  // the bias gradient is left to autograd: these gates came with their bias
  return {d_gates, dc_prev, dh_prev, add_partials(partial.data(), E, groups.count, H, acts.options()).peep};
}

// A whole layer over S steps, the loop in C++: inputs (E, S, n, in) time-major; weight
// (E, in + H, 4H) with contiguous rows. Each step's gates are one product of [x(t), h(t-1)],
// gathered into a block's scratch: no input projection of all steps is written and read back.
// bias (E, 4H) is added in the cell's pass; valid (E, S, n) float or empty. Returns hs, cs,
// tanh_cs (E, S, n, H) and acts (E, S, n, 4H), kept for backward.
std::vector<at::Tensor> layer_forward(at::Tensor inputs, at::Tensor h0, at::Tensor c0, at::Tensor weight,
                                      at::Tensor bias, at::Tensor peep, double forget_bias, at::Tensor valid,
                                      bool bf16) {
  inputs = inputs.contiguous(); h0 = h0.contiguous(); c0 = c0.contiguous();
  const int64_t E = inputs.size(0), S = inputs.size(1), n = inputs.size(2), in = inputs.size(3);
  const int64_t H = h0.size(2), G = 4 * H, width = in + H;
  const auto options = inputs.options();
  auto hs = at::empty({E, S, n, H}, options), cs = at::empty({E, S, n, H}, options);
  auto tcs = at::empty({E, S, n, H}, options), acts = at::empty({E, S, n, G}, options);
  peep = peepholes(peep, E, H, options);
  bias = bias.contiguous();
  if (valid.numel() > 0) valid = valid.contiguous();
  const float* v = data_or_null(valid); const float* P = peep.data_ptr<float>(); const float* Bi = bias.data_ptr<float>();
  const float *H0 = h0.data_ptr<float>(), *C0 = c0.data_ptr<float>(), *X = inputs.data_ptr<float>();
  float *A = acts.data_ptr<float>(), *Hs = hs.data_ptr<float>(), *Cs = cs.data_ptr<float>();
  float* T = tcs.data_ptr<float>();
  const Weight W(weight, bf16);
  const float fb = static_cast<float>(forget_bias);
  for_row_blocks(E, n, [&](int64_t e, int64_t first, int64_t last) {
    const int64_t m = last - first, start = e * n + first;  // the block's first row in (E, n, ·)
    Scratch scratch;
    std::vector<float> x(m * width);
    for (int64_t s = 0; s < S; ++s) {
      const int64_t row = (e * S + s) * n + first;  // the block's first row in (E, S, n, ·)
      const float* hp = s > 0 ? Hs + (row - n) * H : H0 + start * H;
      const float* cp = s > 0 ? Cs + (row - n) * H : C0 + start * H;
      gather_rows(m, {{X + row * in, in, in}, {hp, H, H}}, x.data(), width);
      float* g = A + row * G;
      W.apply(e, m, x.data(), width, g, G, false, scratch);
      for (int64_t b = 0; b < m; ++b)
        forward_row(H, g + b * G, Bi + e * G, cp + b * H, hp + b * H, P + e * 3 * H, fb, v != nullptr && v[row + b] == 0.f,
                    g + b * G, T + (row + b) * H, Cs + (row + b) * H, Hs + (row + b) * H);
    }
    release_tiles(bf16);
  });
  return {hs, cs, tcs, acts};
}

// Gradients of layer_forward given d_hs (E, S, n, H; empty: none) and the final state's dh, dc
// (E, n, H; empty: none). Each step's d[x, h(t-1)] is one product; without ``input_grad`` (the
// data layer) only its h part. The weight's gradient is summed step by step per block in float32
// (WeightGrads), one product over all steps in bfloat16. Returns d_inputs (E, S, n, in; empty
// without ``input_grad``), dh0, dc0, d_weight, d_bias, d_peep.
std::vector<at::Tensor> layer_backward(at::Tensor d_hs, at::Tensor dh_last, at::Tensor dc_last, at::Tensor inputs,
                                       at::Tensor h0, at::Tensor c0, at::Tensor hs, at::Tensor cs, at::Tensor tcs,
                                       at::Tensor acts, at::Tensor weight, at::Tensor peep, at::Tensor valid,
                                       bool input_grad, bool bf16) {
  inputs = inputs.contiguous(); h0 = h0.contiguous(); c0 = c0.contiguous();
  const int64_t E = acts.size(0), S = acts.size(1), n = acts.size(2), H = c0.size(2), G = 4 * H;
  const int64_t in = inputs.size(3), width = in + H;
  const auto options = acts.options();
  auto d_gates = bf16 ? at::empty({E, S, n, G}, options) : at::Tensor();  // float32: per block, per step
  const WeightGrads d_weights(E, n, width, G, options, !bf16);
  auto d_inputs = input_grad ? at::empty({E, S, n, in}, options) : at::Tensor();
  auto dh = dh_last.numel() > 0 ? dh_last.contiguous().clone() : at::zeros({E, n, H}, options);
  auto dc = dc_last.numel() > 0 ? dc_last.contiguous().clone() : at::zeros({E, n, H}, options);
  peep = peepholes(peep, E, H, options);
  if (valid.numel() > 0) valid = valid.contiguous();
  if (d_hs.numel() > 0) d_hs = d_hs.contiguous();
  const auto weight_t = weight.transpose(1, 2).contiguous();  // (E, 4H, in + H): d[x, h_prev] = d_gates W^T
  const Weight Wt(input_grad ? weight_t : weight_t.narrow(2, in, H), bf16);  // without input_grad: dh_prev only
  const float* v = data_or_null(valid); const float* DHs = data_or_null(d_hs); const float* P = peep.data_ptr<float>();
  const float *C0 = c0.data_ptr<float>(), *Cs = cs.data_ptr<float>(), *T = tcs.data_ptr<float>();
  const float* A = acts.data_ptr<float>();
  const float *X = inputs.data_ptr<float>(), *H0 = h0.data_ptr<float>(), *Hs = hs.data_ptr<float>();
  float *DG = bf16 ? d_gates.data_ptr<float>() : nullptr, *DH = dh.data_ptr<float>(), *DC = dc.data_ptr<float>();
  float* DX = input_grad ? d_inputs.data_ptr<float>() : nullptr;
  const Groups groups(n);
  std::vector<float> partial(E * groups.count * kPartial * H, 0.f);
  for_row_blocks(E, n, [&](int64_t e, int64_t first, int64_t last) {
    const int64_t m = last - first, start = e * n + first;
    float* dp = partial.data() + e * groups.count * kPartial * H;  // the member's groups
    float *dh_b = DH + start * H, *dc_b = DC + start * H;  // the block's running dh, dc, updated in place
    std::vector<float> d_x(input_grad ? m * width : 0), dg_step(bf16 ? 0 : m * G), xs_t;
    Scratch scratch;
    for (int64_t s = S - 1; s >= 0; --s) {
      const int64_t row = (e * S + s) * n + first;
      if (DHs != nullptr) for (int64_t k = 0; k < m * H; ++k) dh_b[k] += DHs[row * H + k];
      const float* cp = s > 0 ? Cs + (row - n) * H : C0 + start * H;
      const float* hp = s > 0 ? Hs + (row - n) * H : H0 + start * H;
      float* dg = bf16 ? DG + row * G : dg_step.data();
      for (int64_t b = 0; b < m; ++b)
        backward_row(H, dh_b + b * H, dc_b + b * H, A + (row + b) * G, T + (row + b) * H, cp + b * H,
                     Cs + (row + b) * H, P + e * 3 * H, v != nullptr && v[row + b] == 0.f, dg + b * G,
                     dc_b + b * H, dh_b + b * H, dp + groups.of(first + b) * kPartial * H);
      if (!bf16) d_weights.add(e, first, m, {{X + row * in, in, in}, {hp, H, H}}, dg, s == S - 1, xs_t);
      if (!input_grad) {
        Wt.apply(e, m, dg, G, dh_b, H, true, scratch);  // dh_prev: pass-through + product
        continue;
      }
      Wt.apply(e, m, dg, G, d_x.data(), width, false, scratch);
      for (int64_t b = 0; b < m; ++b) {
        const float* dx = d_x.data() + b * width;
        std::copy_n(dx, in, DX + (row + b) * in);
#pragma omp simd
        for (int64_t k = 0; k < H; ++k) dh_b[b * H + k] += dx[in + k];
      }
    }
    release_tiles(bf16);
  });
  const auto grads = add_partials(partial.data(), E, groups.count, H, options);
  const auto d_weight = bf16 ? at::bmm(at::cat({inputs, previous(h0, hs)}, 3).view({E, S * n, width}).transpose(1, 2),
                                      d_gates.view({E, S * n, G}))
                             : d_weights.total();
  return {d_inputs.defined() ? d_inputs : at::empty({0}, options), dh, dc, d_weight, grads.bias, grads.peep};
}

using Tensors = std::vector<at::Tensor>;

// Where the action decoder's step inputs are: layer 1 takes [vision(t), joints(t-1), h1(t-1)] (the
// joints of step t-1 are joints0 at step 0), layer k > 1 [h_{k-1}(t), h_k(t-1)]. One definition for
// decoder_forward's products and decoder_backward's weight gradients.
struct DecoderInputs {
  const float *vision, *joints0, *joints; int64_t V, J, H, n;
  const Tensors &hs, &h0s;
  // layer k's inputs at step s for the block whose first row is ``row`` in (E, S, n, ·), ``start`` in (E, n, ·)
  StepInputs at(int64_t k, int64_t s, int64_t row, int64_t start) const {
    const float* hp = s > 0 ? hs[k].data_ptr<float>() + (row - n) * H : h0s[k].data_ptr<float>() + start * H;
    if (k > 0) return {{hs[k - 1].data_ptr<float>() + row * H, H, H}, {hp, H, H}};
    const float* jp = s > 0 ? joints + (row - n) * J : joints0 + start * J;
    return {{vision + row * V, V, V}, {jp, J, J}, {hp, H, H}};
  }
};

// The action decoder's L layers over S steps, the loop in C++. Layer 1 takes [vision(t), joints(t-1),
// h1] with weights[0] (E, V + J + H, 4H), layer k > 1 takes [h_{k-1}(t), h_k] with weights[k]
// (E, 2H, 4H), each as one product per step; each layer adds biases[k] (E, 4H); the joints
// tanh(h_L w_out + b_out) (E, n, J) feed the next step. No mask: the decoder is causal, and the
// loss masks the steps past an episode's end. Returns the joints (E, S, n, J), then per layer the
// final h and c, then per layer hs, cs, tanh cs and acts.
Tensors decoder_forward(at::Tensor vision, at::Tensor joints0, at::Tensor w_out, at::Tensor b_out,
                        Tensors h0s, Tensors c0s, Tensors weights, Tensors biases, Tensors peeps, double forget_bias,
                        bool bf16) {
  vision = vision.contiguous(); joints0 = joints0.contiguous(); b_out = b_out.contiguous();
  const int64_t L = weights.size(), E = vision.size(0), S = vision.size(1), n = vision.size(2), V = vision.size(3);
  const int64_t H = h0s[0].size(2), J = joints0.size(2), G = 4 * H;
  const auto options = vision.options();
  const float* VI = vision.data_ptr<float>();
  Tensors hs, cs, tcs, acts;
  std::vector<Weight> W;
  for (int64_t k = 0; k < L; ++k) {
    const int64_t in = k == 0 ? V + J : H;
    hs.push_back(at::empty({E, S, n, H}, options)); cs.push_back(at::empty({E, S, n, H}, options));
    tcs.push_back(at::empty({E, S, n, H}, options));
    acts.push_back(at::empty({E, S, n, G}, options));
    peeps[k] = peepholes(peeps[k], E, H, options);
    h0s[k] = h0s[k].contiguous(); c0s[k] = c0s[k].contiguous();
    biases[k] = biases[k].contiguous();
    W.emplace_back(weights[k], bf16);
  }
  auto joints_out = at::empty({E, S, n, J}, options);
  const auto w_out_t = w_out.transpose(1, 2).contiguous();  // (E, J, H): a contiguous row per joint
  const float *J0 = joints0.data_ptr<float>(), *WOt = w_out_t.data_ptr<float>(), *BO = b_out.data_ptr<float>();
  float* JO = joints_out.data_ptr<float>();
  const DecoderInputs step_inputs{VI, J0, JO, V, J, H, n, hs, h0s};
  const float fb = static_cast<float>(forget_bias);
  for_row_blocks(E, n, [&](int64_t e, int64_t first, int64_t last) {
    const int64_t m = last - first, start = e * n + first;
    Scratch scratch;
    std::vector<float> x(m * std::max(V + J + H, 2 * H));  // a layer's step inputs [(vision,) below, h]
    for (int64_t s = 0; s < S; ++s) {
      const int64_t row = (e * S + s) * n + first;
      for (int64_t k = 0; k < L; ++k) {
        const int64_t width = W[k].K;  // the weight's rows: the step inputs' width
        const StepInputs inputs = step_inputs.at(k, s, row, start);
        const float* hp = inputs.h_prev();
        const float* Ck = cs[k].data_ptr<float>();
        const float* cp = s > 0 ? Ck + (row - n) * H : c0s[k].data_ptr<float>() + start * H;
        float* g = acts[k].data_ptr<float>() + row * G;
        gather_rows(m, inputs, x.data(), width);
        W[k].apply(e, m, x.data(), width, g, G, false, scratch);
        for (int64_t b = 0; b < m; ++b)
          forward_row(H, g + b * G, biases[k].data_ptr<float>() + e * G, cp + b * H, hp + b * H,
                      peeps[k].data_ptr<float>() + e * 3 * H, fb, false,
                      g + b * G, tcs[k].data_ptr<float>() + (row + b) * H,
                      cs[k].data_ptr<float>() + (row + b) * H, hs[k].data_ptr<float>() + (row + b) * H);
      }
      const float* top = hs[L - 1].data_ptr<float>() + row * H;
      for (int64_t b = 0; b < m; ++b) {  // joints = tanh(h_L w_out + b_out), one dot product of H per joint
        float* out = JO + (row + b) * J;
        for (int64_t j = 0; j < J; ++j) {
          const float* w = WOt + (e * J + j) * H;
          out[j] = tanh_(dot(top + b * H, w, H) + BO[e * J + j]);
        }
      }
    }
    release_tiles(bf16);
  });
  Tensors out{joints_out};
  for (int64_t k = 0; k < L; ++k) { out.push_back(hs[k].select(1, S - 1).clone()); out.push_back(cs[k].select(1, S - 1).clone()); }
  for (int64_t k = 0; k < L; ++k) {
    out.push_back(hs[k]); out.push_back(cs[k]); out.push_back(tcs[k]); out.push_back(acts[k]);
  }
  return out;
}

// Gradients of decoder_forward given d_joints (E, S, n, J; empty: none) and per layer the final
// state's dh, dc (empty: none). The layers' weight gradients are summed as in layer_backward, the
// output weight's is one product over all steps; the vision gets no gradient (it is data).
// Returns d_joints0, d_w_out, d_b_out, then per layer dh0, dc0, d_weight, d_bias and d_peep.
Tensors decoder_backward(at::Tensor d_joints, Tensors dh_last, Tensors dc_last, at::Tensor vision, at::Tensor joints0,
                         at::Tensor joints_out, at::Tensor w_out, Tensors h0s, Tensors c0s, Tensors weights,
                         Tensors peeps, Tensors hs, Tensors cs, Tensors tcs, Tensors acts, bool bf16) {
  vision = vision.contiguous(); joints0 = joints0.contiguous();
  const int64_t L = weights.size(), E = joints_out.size(0), S = joints_out.size(1), n = joints_out.size(2);
  const int64_t H = hs[0].size(3), J = joints_out.size(3), G = 4 * H, V = vision.size(3);
  const auto options = joints_out.options();
  if (d_joints.numel() > 0) d_joints = d_joints.contiguous();
  const auto w_out_t = w_out.transpose(1, 2).contiguous();  // (E, J, H)
  Tensors d_gates, dh, dc, weights_t;
  std::vector<WeightGrads> d_weights;
  for (int64_t k = 0; k < L; ++k) {
    if (bf16) d_gates.push_back(at::empty({E, S, n, G}, options));  // float32: per block, per step
    d_weights.emplace_back(E, n, (k == 0 ? V + J : H) + H, G, options, !bf16);
    dh.push_back(dh_last[k].numel() > 0 ? dh_last[k].contiguous().clone() : at::zeros({E, n, H}, options));
    dc.push_back(dc_last[k].numel() > 0 ? dc_last[k].contiguous().clone() : at::zeros({E, n, H}, options));
    peeps[k] = peepholes(peeps[k], E, H, options);
    weights_t.push_back(weights[k].transpose(1, 2).contiguous());  // (E, 4H, [V +] in + H): d_x = d_gates W^T
    if (k == 0) weights_t[0] = weights_t[0].narrow(2, V, J + H);  // the vision needs no gradient
    h0s[k] = h0s[k].contiguous(); c0s[k] = c0s[k].contiguous();
  }
  std::vector<Weight> Wt;
  for (int64_t k = 0; k < L; ++k) Wt.emplace_back(weights_t[k], bf16);
  auto d_pre = at::empty({E, S, n, J}, options);
  auto dj_next = at::zeros({E, n, J}, options);
  const float *DJ = data_or_null(d_joints), *JO = joints_out.data_ptr<float>(), *WOt = w_out_t.data_ptr<float>();
  const float *VI = vision.data_ptr<float>(), *J0 = joints0.data_ptr<float>();
  const DecoderInputs step_inputs{VI, J0, JO, V, J, H, n, hs, h0s};
  float *DP = d_pre.data_ptr<float>(), *DJN = dj_next.data_ptr<float>();
  const Groups groups(n);
  const int64_t per_layer = E * groups.count * kPartial * H;
  std::vector<float> partial(L * per_layer, 0.f);  // per layer, per group
  for_row_blocks(E, n, [&](int64_t e, int64_t first, int64_t last) {
    const int64_t m = last - first, start = e * n + first;
    std::vector<float> d_h(m * H), d_x(m * (std::max(J, H) + H));  // this block's dh of the layer at hand, its input gradient
    std::vector<float> dg_step(bf16 ? 0 : m * G), xs_t;
    Scratch scratch;
    for (int64_t s = S - 1; s >= 0; --s) {
      const int64_t row = (e * S + s) * n + first;
      const float* dh_top = dh[L - 1].data_ptr<float>() + start * H;
      for (int64_t b = 0; b < m; ++b) {
        float* dpre = DP + (row + b) * J;
        for (int64_t j = 0; j < J; ++j) {  // through the tanh
          const float dj = DJN[(start + b) * J + j] + (DJ != nullptr ? DJ[(row + b) * J + j] : 0.f);
          const float y = JO[(row + b) * J + j];
          dpre[j] = dj * (1.f - y * y);
        }
        float* d_hb = d_h.data() + b * H;  // the top layer's h(t): its state and the output
        std::copy_n(dh_top + b * H, H, d_hb);
        for (int64_t j = 0; j < J; ++j) {
          const float* w = WOt + (e * J + j) * H; const float d = dpre[j];
#pragma omp simd
          for (int64_t k = 0; k < H; ++k) d_hb[k] += d * w[k];
        }
      }
      for (int64_t k = L - 1; k >= 0; --k) {
        const int64_t in = k == 0 ? J : H, width = in + H;
        const float* Ck = cs[k].data_ptr<float>();
        const float* cp = s > 0 ? Ck + (row - n) * H : c0s[k].data_ptr<float>() + start * H;
        float* dc_b = dc[k].data_ptr<float>() + start * H;
        float* dg = bf16 ? d_gates[k].data_ptr<float>() + row * G : dg_step.data();
        float* dp = partial.data() + k * per_layer + e * groups.count * kPartial * H;  // the member's groups
        for (int64_t b = 0; b < m; ++b)
          backward_row(H, d_h.data() + b * H, dc_b + b * H, acts[k].data_ptr<float>() + (row + b) * G,
                       tcs[k].data_ptr<float>() + (row + b) * H, cp + b * H, Ck + (row + b) * H,
                       peeps[k].data_ptr<float>() + e * 3 * H, false, dg + b * G, dc_b + b * H, nullptr,
                       dp + groups.of(first + b) * kPartial * H);
        if (!bf16) d_weights[k].add(e, first, m, step_inputs.at(k, s, row, start), dg, s == S - 1, xs_t);
        Wt[k].apply(e, m, dg, G, d_x.data(), width, false, scratch);
        float* dh_b = dh[k].data_ptr<float>() + start * H;
        const float* dh_below = k > 0 ? dh[k - 1].data_ptr<float>() + start * H : nullptr;
        for (int64_t b = 0; b < m; ++b) {
          const float* dx = d_x.data() + b * width;  // [below, h_k(t-1)]
          std::copy_n(dx + in, H, dh_b + b * H);
          if (k > 0) for (int64_t i = 0; i < H; ++i) d_h[b * H + i] = dh_below[b * H + i] + dx[i];  // layer k-1's h(t)
          else std::copy_n(dx, J, DJN + (start + b) * J);  // the joints of step t-1, fed to step t
        }
      }
    }
    release_tiles(bf16);
  });
  std::vector<ParamGrads> grads;
  for (int64_t k = 0; k < L; ++k) grads.push_back(add_partials(partial.data() + k * per_layer, E, groups.count, H,
                                                               options));
  Tensors out{dj_next,
              at::bmm(hs[L - 1].view({E, S * n, H}).transpose(1, 2), d_pre.view({E, S * n, J})), d_pre.sum({1, 2})};
  for (int64_t k = 0; k < L; ++k) {
    out.push_back(dh[k]); out.push_back(dc[k]);
    if (bf16) {  // the step inputs [(vision,) below, h(t-1)] of all steps, for one product
      const auto below = k == 0 ? at::cat({vision, previous(joints0, joints_out)}, 3) : hs[k - 1];
      const auto xs = at::cat({below, previous(h0s[k], hs[k])}, 3);
      out.push_back(at::bmm(xs.view({E, S * n, xs.size(3)}).transpose(1, 2), d_gates[k].view({E, S * n, G})));
    } else {
      out.push_back(d_weights[k].total());
    }
    out.push_back(grads[k].bias);
    out.push_back(grads[k].peep);
  }
  return out;
}

// The recurrences allocate and free buffers of all steps (hundreds of MB for a 12-member batch)
// every iteration. glibc serves blocks over 32 MB with fresh mmap pages, and faulting them in cost
// more than the arithmetic on them; kept in the heap, freed blocks are reused by the next step.
bool keep_freed_memory() {
#ifdef __GLIBC__
  return mallopt(M_MMAP_MAX, 0) == 1 && mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1;
#else
  return false;
#endif
}

// The matrix products of portable numerics (pipeline/nets/gemm.py): C[e] = A[e] B[e] for float32 (E, M, K) and
// (E, K, N), in an order fixed by the shapes alone. Each block of kGemmRows x kGemmCols outputs is one task on one
// thread, its K summed by product() (even chunks of at most 64, one after another), so neither the thread count,
// nor how the threads share the blocks, nor the CPU's caches change any output's sum (MKL's blocking reads them).
constexpr int64_t kGemmRows = 64, kGemmCols = 64;
at::Tensor gemm(at::Tensor A, at::Tensor B) {
  TORCH_CHECK(A.dim() == 3 && B.dim() == 3 && A.size(0) == B.size(0) && A.size(2) == B.size(1),
              "gemm: (E, M, K) x (E, K, N)");
  TORCH_CHECK(A.scalar_type() == at::kFloat && B.scalar_type() == at::kFloat, "gemm: float32 only");
  A = A.contiguous(); B = B.contiguous();
  const int64_t E = A.size(0), M = A.size(1), K = A.size(2), N = B.size(2);
  auto C = at::empty({E, M, N}, A.options());
  if (K == 0) return C.zero_();
  const int64_t mb = (M + kGemmRows - 1) / kGemmRows, nb = (N + kGemmCols - 1) / kGemmCols;
  const float *a = A.data_ptr<float>(), *b = B.data_ptr<float>();
  float* c = C.data_ptr<float>();
  at::parallel_for(0, E * mb * nb, 1, [&](int64_t begin, int64_t end) {
    for (int64_t task = begin; task < end; ++task) {
      const int64_t e = task / (mb * nb), i0 = (task / nb % mb) * kGemmRows, j0 = task % nb * kGemmCols;
      product(std::min(kGemmRows, M - i0), std::min(kGemmCols, N - j0), K, a + (e * M + i0) * K, K,
              b + e * K * N + j0, N, c + (e * M + i0) * N + j0, N, false);
    }
  });
  return C;
}

// Whether this build's brgemm micro-kernel runs here (it needs oneDNN's ukernel API).
bool products_work() {
  try {
    const float a[4] = {1.f, 2.f, 3.f, 4.f}, b[4] = {1.f, 0.f, 0.f, 1.f};
    float c[4] = {0.f, 0.f, 0.f, 0.f};
    product(2, 2, 2, a, 2, b, 2, c, 2, false);
    return c[0] == 1.f && c[1] == 2.f && c[2] == 3.f && c[3] == 4.f;
  } catch (const std::exception&) {
    return false;
  }
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("gemm", &gemm, "batched float32 matrix products in an order fixed by the shapes (portable numerics)");
  m.def("products_work", &products_work, "whether the per-block matrix products (brgemm) run on this machine");
  m.def("bf16_kernel", &bf16_kernel, "whether oneDNN's bfloat16 brgemm (AMX) runs on this machine");
  m.def("keep_freed_memory", &keep_freed_memory, "glibc: serve large blocks from the heap and keep them when freed");
  m.def("cell_forward", &cell_forward, "fused peephole LSTM cell, forward");
  m.def("cell_backward", &cell_backward, "fused peephole LSTM cell, backward");
  m.def("layer_forward", &layer_forward, "fused peephole LSTM layer over all steps, forward");
  m.def("layer_backward", &layer_backward, "fused peephole LSTM layer over all steps, backward");
  m.def("decoder_forward", &decoder_forward, "fused action decoder over all steps, forward");
  m.def("decoder_backward", &decoder_backward, "fused action decoder over all steps, backward");
}
