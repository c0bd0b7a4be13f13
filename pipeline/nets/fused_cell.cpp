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
#include <algorithm>
#include <cstdint>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <vector>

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

// An (E, n, K) float view whose rows are contiguous: members and rows may have any stride, so
// the steps of a time-major (E, S, n, K) tensor are used in place.
struct Rows {
  float* p; int64_t se, sr;
  explicit Rows(const at::Tensor& t) : p(t.data_ptr<float>()), se(t.stride(0)), sr(t.stride(1)) {
    TORCH_CHECK(t.dim() == 3 && t.stride(2) == 1, "fused cell: rows must be contiguous");
  }
  float* at(int64_t e, int64_t b) const { return p + e * se + b * sr; }
};

// A validity mask (E, n) per step: nullptr for none; element (e, b) at v[e * se + b].
struct Mask {
  const float* v; int64_t se;
  bool pass(int64_t e, int64_t b) const { return v != nullptr && v[e * se + b] == 0.f; }
};

// The cell forward for every row: gates (incl. bias and products) -> acts (i, tanh j, f, o), tanh c, c, h.
void forward_rows(int64_t E, int64_t n, int64_t H, const Rows& g, const Rows& cp, const Rows& hp, const float* p,
                  float fb, Mask mask, const Rows& a, const Rows& t, const Rows& c, const Rows& h) {
  at::parallel_for(0, E * n, 8, [&](int64_t begin, int64_t end) {
    for (int64_t r = begin; r < end; ++r) {
      const int64_t e = r / n, b = r % n;
      const float* gr = g.at(e, b); const float* cpr = cp.at(e, b); const float* hpr = hp.at(e, b);
      const float* pi = p + e * 3 * H;
      float* ar = a.at(e, b); float* tr = t.at(e, b); float* cr = c.at(e, b); float* hr = h.at(e, b);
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
      if (mask.pass(e, b)) {  // a padded step: the state passes through unchanged
        for (int64_t k = 0; k < H; ++k) { cr[k] = cpr[k]; hr[k] = hpr[k]; }
      }
    }
  });
}

// The cell backward for every row, given dh, dc of its outputs: d_gates, dc_prev, and (where
// dhp_out is given) dh_prev's masked pass-through part; adds each member's peephole gradient to dp.
void backward_rows(int64_t E, int64_t n, int64_t H, const Rows& dh, const Rows& dc, const Rows& a, const Rows& t,
                   const Rows& cp, const Rows& cn, const float* p, Mask mask, const Rows& dg, const Rows& dcp_out,
                   const Rows* dhp_out, float* dp) {
  // in blocks of rows, in parallel; each block sums its peephole gradient apart, and the blocks'
  // sums are added in a fixed order, so the result does not depend on the number of threads
  constexpr int64_t block = 16;
  const int64_t blocks = (n + block - 1) / block;
  std::vector<float> partial(E * blocks * 3 * H, 0.f);
  at::parallel_for(0, E * blocks, 1, [&](int64_t task_begin, int64_t task_end) {
   for (int64_t task = task_begin; task < task_end; ++task) {
    const int64_t e = task / blocks, first = (task % blocks) * block, last = std::min(n, first + block);
    const float* pi = p + e * 3 * H; float* dpe = partial.data() + task * 3 * H;
    for (int64_t b = first; b < last; ++b) {
      const float* dhr = dh.at(e, b); const float* dcr = dc.at(e, b); const float* ar = a.at(e, b);
      const float* tr = t.at(e, b); const float* cpr = cp.at(e, b); const float* cnr = cn.at(e, b);
      float* dgr = dg.at(e, b); float* dco = dcp_out.at(e, b);
      float* dho = dhp_out != nullptr ? dhp_out->at(e, b) : nullptr;
      if (mask.pass(e, b)) {  // the state passed through unchanged
        for (int64_t k = 0; k < 4 * H; ++k) dgr[k] = 0.f;
        for (int64_t k = 0; k < H; ++k) { dco[k] = dcr[k]; if (dho != nullptr) dho[k] = dhr[k]; }
        continue;
      }
#pragma omp simd
      for (int64_t k = 0; k < H; ++k) {
        const float i = ar[k], j = ar[H + k], f = ar[2 * H + k], o = ar[3 * H + k], tanh_c = tr[k], c0 = cpr[k];
        const float d_o = dhr[k] * tanh_c * o * (1.f - o);
        const float d_c = dcr[k] + dhr[k] * o * (1.f - tanh_c * tanh_c) + d_o * pi[2 * H + k];
        const float d_i = d_c * j * i * (1.f - i);
        const float d_j = d_c * i * (1.f - j * j);
        const float d_f = d_c * c0 * f * (1.f - f);
        dgr[k] = d_i; dgr[H + k] = d_j; dgr[2 * H + k] = d_f; dgr[3 * H + k] = d_o;
        dco[k] = d_c * f + d_i * pi[k] + d_f * pi[H + k];
        dpe[k] += d_i * c0; dpe[H + k] += d_f * c0; dpe[2 * H + k] += d_o * cnr[k];
      }
      if (dho != nullptr) for (int64_t k = 0; k < H; ++k) dho[k] = 0.f;
    }
   }
  });
  for (int64_t task = 0; task < E * blocks; ++task) {
    float* dpe = dp + (task / blocks) * 3 * H; const float* part = partial.data() + task * 3 * H;
    for (int64_t k = 0; k < 3 * H; ++k) dpe[k] += part[k];
  }
}

// unconditional loads vectorise: a cell without peepholes peeps through zeros
at::Tensor peepholes(const at::Tensor& peep, int64_t E, int64_t H, const at::TensorOptions& options) {
  return peep.numel() > 0 ? peep.contiguous() : at::zeros({E, 3, H}, options);
}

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
  forward_rows(E, B, H, Rows(gates), Rows(c_prev), Rows(h_prev), peep.data_ptr<float>(),
               static_cast<float>(forget_bias), Mask{valid.numel() > 0 ? valid.data_ptr<float>() : nullptr, B},
               Rows(acts), Rows(tc), Rows(c), Rows(h));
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
  auto d_peep = at::zeros({E, 3, H}, acts.options());
  const Rows dh_rows(dh_prev);
  backward_rows(E, B, H, Rows(dh), Rows(dc), Rows(acts), Rows(tc), Rows(c_prev), Rows(c_new), peep.data_ptr<float>(),
                Mask{valid.numel() > 0 ? valid.data_ptr<float>() : nullptr, B}, Rows(d_gates), Rows(dc_prev), &dh_rows,
                d_peep.data_ptr<float>());
  return {d_gates, dc_prev, dh_prev, d_peep};
}

// A whole layer over S steps, the loop in C++: gates_x (E, S, n, 4H) time-major, the input
// product plus bias of every step (overwritten: each step's recurrent product is added in place);
// h0, c0 (E, n, H); recurrent (E, H, 4H); valid (E, S, n) float or empty. Returns hs, cs,
// tanh_cs (E, S, n, H) and acts (E, S, n, 4H), all kept for backward.
std::vector<at::Tensor> layer_forward(at::Tensor gates_x, at::Tensor h0, at::Tensor c0, at::Tensor recurrent,
                                      at::Tensor peep, double forget_bias, at::Tensor valid) {
  gates_x = gates_x.contiguous(); h0 = h0.contiguous(); c0 = c0.contiguous();
  const int64_t E = gates_x.size(0), S = gates_x.size(1), n = gates_x.size(2), H = h0.size(2);
  const auto options = gates_x.options();
  auto hs = at::empty({E, S, n, H}, options), cs = at::empty({E, S, n, H}, options);
  auto tcs = at::empty({E, S, n, H}, options), acts = at::empty({E, S, n, 4 * H}, options);
  peep = peepholes(peep, E, H, options);
  if (valid.numel() > 0) valid = valid.contiguous();
  const float* v = valid.numel() > 0 ? valid.data_ptr<float>() : nullptr;
  at::Tensor h = h0, c = c0;
  for (int64_t s = 0; s < S; ++s) {
    const auto gates = gates_x.select(1, s).baddbmm_(h, recurrent);  // in place: no copy of the step's inputs
    forward_rows(E, n, H, Rows(gates), Rows(c), Rows(h), peep.data_ptr<float>(), static_cast<float>(forget_bias),
                 Mask{v != nullptr ? v + s * n : nullptr, S * n}, Rows(acts.select(1, s)), Rows(tcs.select(1, s)),
                 Rows(cs.select(1, s)), Rows(hs.select(1, s)));
    h = hs.select(1, s); c = cs.select(1, s);
  }
  return {hs, cs, tcs, acts};
}

// Gradients of layer_forward given d_hs (E, S, n, H; empty: none) and the final state's dh, dc
// (E, n, H; empty: none). The recurrent weight's gradient is one product over all steps, not one
// per step. Returns d_gates_x (E, S, n, 4H), dh0, dc0, d_recurrent, d_peep.
std::vector<at::Tensor> layer_backward(at::Tensor d_hs, at::Tensor dh_last, at::Tensor dc_last, at::Tensor h0,
                                       at::Tensor c0, at::Tensor hs, at::Tensor cs, at::Tensor tcs, at::Tensor acts,
                                       at::Tensor recurrent, at::Tensor peep, at::Tensor valid) {
  h0 = h0.contiguous(); c0 = c0.contiguous();
  const int64_t E = acts.size(0), S = acts.size(1), n = acts.size(2), H = h0.size(2);
  const auto options = acts.options();
  auto d_gates = at::empty({E, S, n, 4 * H}, options);
  auto dh = dh_last.numel() > 0 ? dh_last.contiguous().clone() : at::zeros({E, n, H}, options);
  auto dc = dc_last.numel() > 0 ? dc_last.contiguous().clone() : at::zeros({E, n, H}, options);
  auto dc_prev = at::empty({E, n, H}, options), dh_pass = at::empty({E, n, H}, options);
  auto d_peep = at::zeros({E, 3, H}, options);
  peep = peepholes(peep, E, H, options);
  if (valid.numel() > 0) valid = valid.contiguous();
  if (d_hs.numel() > 0) d_hs = d_hs.contiguous();
  const float* v = valid.numel() > 0 ? valid.data_ptr<float>() : nullptr;
  const auto recurrent_t = recurrent.transpose(1, 2);
  const Rows pass_rows(dh_pass);
  for (int64_t s = S - 1; s >= 0; --s) {
    if (d_hs.numel() > 0) dh.add_(d_hs.select(1, s));
    const auto c_prev = s > 0 ? cs.select(1, s - 1) : c0;
    const auto d_gates_s = d_gates.select(1, s);
    backward_rows(E, n, H, Rows(dh), Rows(dc), Rows(acts.select(1, s)), Rows(tcs.select(1, s)), Rows(c_prev),
                  Rows(cs.select(1, s)), peep.data_ptr<float>(), Mask{v != nullptr ? v + s * n : nullptr, S * n},
                  Rows(d_gates_s), Rows(dc_prev), &pass_rows, d_peep.data_ptr<float>());
    if (v != nullptr) at::baddbmm_out(dh, dh_pass, d_gates_s, recurrent_t);  // dh_prev: pass-through + product
    else at::bmm_out(dh, d_gates_s, recurrent_t);  // nothing passes through without a mask
    std::swap(dc, dc_prev);
  }
  // h(t-1) of every step beside the step's gate gradients: one (H x S n) x (S n x 4H) product
  const auto h_prev = at::cat({h0.unsqueeze(1), hs.narrow(1, 0, S - 1)}, 1).view({E, S * n, H});
  auto d_recurrent = at::bmm(h_prev.transpose(1, 2), d_gates.view({E, S * n, 4 * H}));
  return {d_gates, dh, dc, d_recurrent, d_peep};
}

using Tensors = std::vector<at::Tensor>;

// The action decoder's L layers over S steps, the loop in C++. Layer 1 takes [joints(t-1), h1]
// (the vision half of its product, with its bias, is vision_gates (E, S, n, 4H), overwritten),
// layer k > 1 takes [h_{k-1}(t), h_k] with weights[k] (E, 2H, 4H) and biases[k] (E, 4H); the joints
// tanh(h_L w_out + b_out) (E, n, J) feed the next step. No mask: the decoder is causal, and the
// loss masks the steps past an episode's end. Returns the joints (E, S, n, J), then per layer
// the final h and c, then per layer the inputs xs (E, S, n, in + H), hs, cs, tanh cs and acts.
Tensors decoder_forward(at::Tensor vision_gates, at::Tensor joints0, at::Tensor w_out, at::Tensor b_out,
                        Tensors h0s, Tensors c0s, Tensors weights, Tensors biases, Tensors peeps, double forget_bias) {
  vision_gates = vision_gates.contiguous();
  const int64_t L = weights.size(), E = vision_gates.size(0), S = vision_gates.size(1), n = vision_gates.size(2);
  const int64_t H = h0s[0].size(2), J = joints0.size(2);
  const auto options = vision_gates.options();
  Tensors xs, hs, cs, tcs, acts, h, c;
  for (int64_t k = 0; k < L; ++k) {
    const int64_t in = k == 0 ? J : H;
    xs.push_back(at::empty({E, S, n, in + H}, options));
    hs.push_back(at::empty({E, S, n, H}, options)); cs.push_back(at::empty({E, S, n, H}, options));
    tcs.push_back(at::empty({E, S, n, H}, options)); acts.push_back(at::empty({E, S, n, 4 * H}, options));
    peeps[k] = peepholes(peeps[k], E, H, options);
    h.push_back(h0s[k].contiguous()); c.push_back(c0s[k].contiguous());
  }
  auto joints_out = at::empty({E, S, n, J}, options), gates = at::empty({E, n, 4 * H}, options);
  const auto b_out_rows = b_out.unsqueeze(1);
  at::Tensor below = joints0;
  for (int64_t s = 0; s < S; ++s) {
    for (int64_t k = 0; k < L; ++k) {
      const int64_t in = k == 0 ? J : H;
      const auto x = xs[k].select(1, s);
      x.narrow(2, 0, in).copy_(below);
      x.narrow(2, in, H).copy_(h[k]);
      // layer 1 in place in vision_gates (no copy of it), the others from their bias
      const auto gates_k = k == 0 ? vision_gates.select(1, s).baddbmm_(x, weights[k])
                                  : at::baddbmm_out(gates, biases[k].unsqueeze(1), x, weights[k]);
      forward_rows(E, n, H, Rows(gates_k), Rows(c[k]), Rows(h[k]), peeps[k].data_ptr<float>(),
                   static_cast<float>(forget_bias), Mask{nullptr, 0}, Rows(acts[k].select(1, s)),
                   Rows(tcs[k].select(1, s)), Rows(cs[k].select(1, s)), Rows(hs[k].select(1, s)));
      h[k] = hs[k].select(1, s); c[k] = cs[k].select(1, s);
      below = h[k];
    }
    below = at::baddbmm(b_out_rows, below, w_out).tanh_();
    joints_out.select(1, s).copy_(below);
  }
  Tensors out{joints_out};
  for (int64_t k = 0; k < L; ++k) { out.push_back(h[k].clone()); out.push_back(c[k].clone()); }
  for (int64_t k = 0; k < L; ++k) {
    out.push_back(xs[k]); out.push_back(hs[k]); out.push_back(cs[k]); out.push_back(tcs[k]); out.push_back(acts[k]);
  }
  return out;
}

// Gradients of decoder_forward given d_joints (E, S, n, J; empty: none) and per layer the final
// state's dh, dc (empty: none). Every weight gradient is one product over all steps. Returns
// d_vision_gates, d_joints0, d_w_out, d_b_out, then per layer dh0, dc0, d_weight, d_bias (empty
// for layer 1, whose bias is in vision_gates) and d_peep.
Tensors decoder_backward(at::Tensor d_joints, Tensors dh_last, Tensors dc_last, at::Tensor joints_out,
                         at::Tensor w_out, Tensors c0s, Tensors weights, Tensors peeps, Tensors xs, Tensors hs,
                         Tensors cs, Tensors tcs, Tensors acts) {
  const int64_t L = weights.size(), E = joints_out.size(0), S = joints_out.size(1), n = joints_out.size(2);
  const int64_t H = hs[0].size(3), J = joints_out.size(3);
  const auto options = joints_out.options();
  if (d_joints.numel() > 0) d_joints = d_joints.contiguous();
  Tensors d_gates, dh, dc, d_peep, weights_t;
  for (int64_t k = 0; k < L; ++k) {
    d_gates.push_back(at::empty({E, S, n, 4 * H}, options));
    dh.push_back(dh_last[k].numel() > 0 ? dh_last[k].contiguous().clone() : at::zeros({E, n, H}, options));
    dc.push_back(dc_last[k].numel() > 0 ? dc_last[k].contiguous().clone() : at::zeros({E, n, H}, options));
    d_peep.push_back(at::zeros({E, 3, H}, options));
    peeps[k] = peepholes(peeps[k], E, H, options);
    weights_t.push_back(weights[k].transpose(1, 2));
    c0s[k] = c0s[k].contiguous();
  }
  auto d_pre = at::empty({E, S, n, J}, options), dc_prev = at::empty({E, n, H}, options);
  auto dj_next = at::zeros({E, n, J}, options);
  const auto w_out_t = w_out.transpose(1, 2);
  for (int64_t s = S - 1; s >= 0; --s) {
    auto dj = d_joints.numel() > 0 ? dj_next + d_joints.select(1, s) : dj_next;
    const auto j = joints_out.select(1, s);
    const auto d_pre_s = d_pre.select(1, s);
    d_pre_s.copy_(dj * (j * j).neg_().add_(1));  // through the tanh
    at::Tensor d_h = at::baddbmm(dh[L - 1], d_pre_s, w_out_t);  // the top layer's h(t): state + output
    for (int64_t k = L - 1; k >= 0; --k) {
      const int64_t in = k == 0 ? J : H;
      const auto d_gates_s = d_gates[k].select(1, s);
      backward_rows(E, n, H, Rows(d_h), Rows(dc[k]), Rows(acts[k].select(1, s)), Rows(tcs[k].select(1, s)),
                    Rows(s > 0 ? cs[k].select(1, s - 1) : c0s[k]), Rows(cs[k].select(1, s)), peeps[k].data_ptr<float>(),
                    Mask{nullptr, 0}, Rows(d_gates_s), Rows(dc_prev), nullptr, d_peep[k].data_ptr<float>());
      std::swap(dc[k], dc_prev);
      const auto d_x = at::bmm(d_gates_s, weights_t[k]);  // (E, n, in + H): [below, h_k(t-1)]
      dh[k] = d_x.narrow(2, in, H);
      if (k > 0) d_h = dh[k - 1] + d_x.narrow(2, 0, in);  // layer k-1's h(t): its state and layer k's input
      else dj_next = d_x.narrow(2, 0, in).contiguous();  // the joints of step t-1, fed to step t
    }
  }
  Tensors out{d_gates[0], dj_next,
              at::bmm(hs[L - 1].view({E, S * n, H}).transpose(1, 2), d_pre.view({E, S * n, J})), d_pre.sum({1, 2})};
  for (int64_t k = 0; k < L; ++k) {
    const int64_t width = xs[k].size(3);
    out.push_back(dh[k].contiguous()); out.push_back(dc[k]);
    out.push_back(at::bmm(xs[k].view({E, S * n, width}).transpose(1, 2), d_gates[k].view({E, S * n, 4 * H})));
    out.push_back(k == 0 ? at::Tensor() : d_gates[k].sum({1, 2}));
    out.push_back(d_peep[k]);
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

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("keep_freed_memory", &keep_freed_memory, "glibc: serve large blocks from the heap and keep them when freed");
  m.def("cell_forward", &cell_forward, "fused peephole LSTM cell, forward");
  m.def("cell_backward", &cell_backward, "fused peephole LSTM cell, backward");
  m.def("layer_forward", &layer_forward, "fused peephole LSTM layer over all steps, forward");
  m.def("layer_backward", &layer_backward, "fused peephole LSTM layer over all steps, backward");
  m.def("decoder_forward", &decoder_forward, "fused action decoder over all steps, forward");
  m.def("decoder_backward", &decoder_backward, "fused action decoder over all steps, backward");
}
