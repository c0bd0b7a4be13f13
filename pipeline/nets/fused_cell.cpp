// The peephole LSTM cell's element-wise maths as one fused pass, forward and backward.
//
// Everything after the gate matrix products — peepholes, sigmoids, tanh, state update and the
// validity mask — reads each value once and writes each result once, instead of the ~20
// separate tensor operations (and their autograd nodes) of the eager cell. The maths is that of
// pipeline/nets/peephole.py (TensorFlow LSTMCell(use_peepholes=True), gate order i, j, f, o);
// tests/nets/test_fused.py checks forward values and gradients against the eager cell.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <cmath>
#include <cstdint>

namespace {

// exp as the Cephes polynomial (about 1 ulp), plain arithmetic so that gcc vectorises the loops;
// sigmoid and tanh are built on it.
inline float exp_(float x) {
  x = std::fmin(std::fmax(x, -87.3f), 88.3f);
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

}  // namespace

// gates (E, B, 4H): pre-activations incl. bias; c_prev, h_prev (E, B, H); peep (E, 3, H) or empty;
// valid (E, B) float or empty. Returns h, c, acts (i, tanh j, f, o; (E, B, 4H)) and tanh(c).
std::vector<at::Tensor> cell_forward(at::Tensor gates, at::Tensor c_prev, at::Tensor h_prev, at::Tensor peep,
                                     double forget_bias, at::Tensor valid) {
  gates = gates.contiguous(); c_prev = c_prev.contiguous(); h_prev = h_prev.contiguous();
  const int64_t E = gates.size(0), B = gates.size(1), H = c_prev.size(2);
  auto h = at::empty_like(c_prev), c = at::empty_like(c_prev), tc = at::empty_like(c_prev);
  auto acts = at::empty_like(gates);
  const bool has_mask = valid.numel() > 0;
  // unconditional loads vectorise: a cell without peepholes peeps through zeros
  peep = peep.numel() > 0 ? peep.contiguous() : at::zeros({E, 3, H}, gates.options());
  if (has_mask) valid = valid.contiguous();
  const float* g = gates.data_ptr<float>(); const float* cp = c_prev.data_ptr<float>();
  const float* hp = h_prev.data_ptr<float>(); const float* p = peep.data_ptr<float>();
  const float* v = has_mask ? valid.data_ptr<float>() : nullptr;
  float* ho = h.data_ptr<float>(); float* co = c.data_ptr<float>(); float* a = acts.data_ptr<float>();
  float* t = tc.data_ptr<float>();
  const float fb = static_cast<float>(forget_bias);
  at::parallel_for(0, E * B, 8, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const int64_t e = r / B;
      const float* gr = g + r * 4 * H; const float* cpr = cp + r * H; const float* hpr = hp + r * H;
      float* ar = a + r * 4 * H;
      const float* pi = p + e * 3 * H;
      float* hr = ho + r * H; float* cr = co + r * H; float* tr = t + r * H;
#pragma omp simd
      for (int64_t k = 0; k < H; ++k) {
        const float c0 = cpr[k];
        const float i = sigmoid(gr[k] + pi[k] * c0);
        const float j = tanh_(gr[H + k]);
        const float f = sigmoid(gr[2 * H + k] + pi[H + k] * c0 + fb);
        const float c1 = f * c0 + i * j;
        const float o = sigmoid(gr[3 * H + k] + pi[2 * H + k] * c1);
        const float tanh_c = tanh_(c1);
        ar[k] = i; ar[H + k] = j; ar[2 * H + k] = f; ar[3 * H + k] = o;
        tr[k] = tanh_c;
        cr[k] = c1;
        hr[k] = o * tanh_c;
      }
      if (has_mask && v[r] == 0.f) {  // a padded step: the state passes through unchanged
        for (int64_t k = 0; k < H; ++k) { cr[k] = cpr[k]; hr[k] = hpr[k]; }
      }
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
  peep = peep.contiguous();
  if (valid.numel() > 0) valid = valid.contiguous();
  const int64_t E = acts.size(0), B = acts.size(1), H = c_prev.size(2);
  auto d_gates = at::empty_like(acts), dc_prev = at::empty_like(c_prev), dh_prev = at::empty_like(c_prev);
  const bool has_mask = valid.numel() > 0;
  if (peep.numel() == 0) peep = at::zeros({E, 3, H}, acts.options());
  auto d_peep = at::zeros({E, 3, H}, acts.options());
  const float* dhp = dh.data_ptr<float>(); const float* dcp = dc.data_ptr<float>();
  const float* a = acts.data_ptr<float>(); const float* t = tc.data_ptr<float>();
  const float* cp = c_prev.data_ptr<float>(); const float* cn = c_new.data_ptr<float>();
  const float* p = peep.data_ptr<float>();
  const float* v = has_mask ? valid.data_ptr<float>() : nullptr;
  float* dg = d_gates.data_ptr<float>(); float* dcpo = dc_prev.data_ptr<float>(); float* dhpo = dh_prev.data_ptr<float>();
  float* dp = d_peep.data_ptr<float>();
  // by member: each member's peephole gradient is summed over its rows in place, with no
  // (E, B, 3H) buffer to fill and reduce
  at::parallel_for(0, E, 1, [&](int64_t e_begin, int64_t e_end) {
   for (int64_t e = e_begin; e < e_end; ++e) {
    const float* pi = p + e * 3 * H; float* dpe = dp + e * 3 * H;
    for (int64_t r = e * B; r < (e + 1) * B; ++r) {
      const float* ar = a + r * 4 * H; float* dgr = dg + r * 4 * H;
      if (has_mask && v[r] == 0.f) {  // the state passed through unchanged
        for (int64_t k = 0; k < 4 * H; ++k) dgr[k] = 0.f;
        for (int64_t k = 0; k < H; ++k) { dcpo[r * H + k] = dcp[r * H + k]; dhpo[r * H + k] = dhp[r * H + k]; }
        continue;
      }
#pragma omp simd
      for (int64_t k = 0; k < H; ++k) {
        const int64_t x = r * H + k;
        const float i = ar[k], j = ar[H + k], f = ar[2 * H + k], o = ar[3 * H + k], tanh_c = t[x], c0 = cp[x];
        const float d_o = dhp[x] * tanh_c * o * (1.f - o);
        const float d_c = dcp[x] + dhp[x] * o * (1.f - tanh_c * tanh_c) + d_o * pi[2 * H + k];
        const float d_i = d_c * j * i * (1.f - i);
        const float d_j = d_c * i * (1.f - j * j);
        const float d_f = d_c * c0 * f * (1.f - f);
        dgr[k] = d_i; dgr[H + k] = d_j; dgr[2 * H + k] = d_f; dgr[3 * H + k] = d_o;
        dcpo[x] = d_c * f + d_i * pi[k] + d_f * pi[H + k];
        dhpo[x] = 0.f;
        dpe[k] += d_i * c0; dpe[H + k] += d_f * c0; dpe[2 * H + k] += d_o * cn[x];
      }
    }
   }
  });
  return {d_gates, dc_prev, dh_prev, d_peep};
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("cell_forward", &cell_forward, "fused peephole LSTM cell, forward");
  m.def("cell_backward", &cell_backward, "fused peephole LSTM cell, backward");
}
