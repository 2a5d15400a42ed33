//! Actor and critic networks, Gumbel-softmax, and the polyak (soft target) update.

use burn::module::{Module, Param, ParamId};
use burn::nn::Linear;
use burn::optim::GradientsParams;
use burn::tensor::activation::{relu, softmax, tanh};
use burn::tensor::{Device, Tensor, TensorData};
use rand::RngCore;

use crate::env::ActionHead;
use crate::rng::Pcg64;

/// A ReLU multi-layer perceptron `input → hidden → … → output (linear)`.
///
/// Weights are Glorot-uniform and biases zero, as `tf.contrib.layers.fully_connected`
/// initialises them (`mpe-spec.md` §7.2); every draw comes from the given RNG, so the same
/// seed gives the same network on every device.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

/// One `y = x·W + b` layer with `W ~ U(±sqrt(6/(fan_in + fan_out)))` and `b = 0`.
pub(crate) fn glorot_linear(
    fan_in: usize,
    fan_out: usize,
    rng: &mut Pcg64,
    device: &Device,
) -> Linear {
    glorot_linear_scaled(fan_in, fan_out, None, rng, device)
}

/// [`glorot_linear`] with its weights drawn then multiplied by `scale` (PIC's head: 0.1).
pub(crate) fn glorot_linear_scaled(
    fan_in: usize,
    fan_out: usize,
    scale: Option<f64>,
    rng: &mut Pcg64,
    device: &Device,
) -> Linear {
    let (weight_id, bias_id) = layer_ids(rng);
    let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
    let w: Vec<f32> = (0..fan_in * fan_out)
        .map(|_| {
            let w = rng.uniform(-limit, limit);
            scale.map_or(w, |s| w * s) as f32
        })
        .collect();
    let w = Tensor::from_data(TensorData::new(w, [fan_in, fan_out]), device);
    let b = Tensor::zeros([fan_out], device);
    Linear {
        weight: with_id(Param::from_tensor(w), weight_id),
        bias: Some(with_id(Param::from_tensor(b), bias_id)),
    }
}

/// `p` (a trainable parameter as `Param::from_tensor` makes it) under the id `id`.
pub(crate) fn with_id<const D: usize>(mut p: Param<Tensor<D>>, id: ParamId) -> Param<Tensor<D>> {
    p.id = id;
    p
}

/// A layer's two parameter ids, read off the RNG's state without drawing from it (the draws, and
/// so every result, are as before). burn would take them from its own unseeded generator, and the
/// ids are written into every checkpoint (and key Adam's state): the same seed then gave
/// checkpoints that differed in those bytes. Unique as burn's are: the next layer's ids come from
/// a state `fan_in · fan_out` draws on.
pub(crate) fn layer_ids(rng: &Pcg64) -> (ParamId, ParamId) {
    let peek = rng.clone().next_u64();
    (
        ParamId::from(peek),
        ParamId::from(peek ^ 0x9E37_79B9_7F4A_7C15),
    )
}

impl Mlp {
    /// `sizes = [input, hidden…, output]`.
    pub fn new(sizes: &[usize], rng: &mut Pcg64, device: &Device) -> Self {
        let layers = sizes
            .windows(2)
            .map(|w| glorot_linear(w[0], w[1], rng, device))
            .collect();
        Self { layers }
    }

    /// # Shapes
    /// `x: [batch, input]` → `[batch, output]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        self.layers.iter().enumerate().fold(x, |x, (k, layer)| {
            let y = layer.forward(x);
            if k < last { relu(y) } else { y }
        })
    }

    /// A shared network's rows for the `m` agents of a group, stacked `[m·b, output]`: block k
    /// is the network on `x_k ⊕ e_k` (`blocks[k]: [b, input − m]`, e_k the one-hot of k among
    /// m). The first layer splits its weight into the inputs' rows W_x and the index's rows
    /// W_e, so `(x_k ⊕ e_k)·W = x_k·W_x + W_e[k]`: no `[m·b, input]` copy with the one-hots.
    pub fn forward_indexed(&self, blocks: Vec<Tensor<2>>) -> Tensor<2> {
        let m = blocks.len();
        self.forward_stacked(Tensor::cat(blocks, 0), m)
    }

    /// [`Mlp::forward_indexed`] on its blocks already stacked: `x: [m·b, input − m]`.
    pub fn forward_stacked(&self, x: Tensor<2>, m: usize) -> Tensor<2> {
        let xw = x.matmul(self.split_first(m).0); // [m·b, h]
        let [mb, h] = xw.dims();
        let z = xw.reshape([m, mb / m, h]).add(self.index_term(m, mb / m));
        self.rest_from(z.reshape([mb, h]))
    }

    /// [`Mlp::forward_indexed`] where every agent's block is the same `x` (`[b, input − m]`):
    /// its first-layer product is computed once.
    pub fn forward_indexed_same(&self, x: Tensor<2>, m: usize) -> Tensor<2> {
        let xw = x.matmul(self.split_first(m).0); // [b, h]
        let [b, h] = xw.dims();
        // the m blocks of `xw + index_k` in one broadcast add, without m copies of `xw`
        let z = xw.reshape([1, b, h]).add(self.index_term(m, b));
        self.rest_from(z.reshape([m * b, h]))
    }

    /// [`Mlp::forward_indexed`] where agent k's block is `x` with its columns `c_k..c_k + d`
    /// replaced by `replace[k] = (c_k, r_k)` (`r_k: [b, d]`, one d for all): a critic's input
    /// with agent k's action fresh. `x·W_x` is computed once and block k adds
    /// `(r_k − x_{c_k})·W_x[c_k]`, the m products as one batched product.
    pub fn forward_indexed_replacing(
        &self,
        x: Tensor<2>,
        replace: Vec<(usize, Tensor<2>)>,
    ) -> Tensor<2> {
        let m = replace.len();
        let b = x.dims()[0];
        let [_, h] = self.layers[0].weight.dims();
        let wx = self.split_first(m).0;
        let base = x.clone().matmul(wx.clone());
        let d = replace[0].1.dims()[1];
        let (deltas, rows): (Vec<Tensor<3>>, Vec<Tensor<3>>) = replace
            .into_iter()
            .map(|(c, r)| {
                assert_eq!(r.dims()[1], d, "every replaced block is {d} wide");
                let old = x.clone().slice([0..b, c..c + d]);
                let w = wx.clone().slice([c..c + d, 0..h]);
                (r.sub(old).reshape([1, b, d]), w.reshape([1, d, h]))
            })
            .unzip();
        let change = Tensor::cat(deltas, 0).matmul(Tensor::cat(rows, 0)); // [m, b, h]
        let z = base
            .reshape([1, b, h])
            .add(change)
            .add(self.index_term(m, b));
        self.rest_from(z.reshape([m * b, h]))
    }

    /// The first layer's weight as (W_x, W_e): the rows of the inputs, the last `m` rows (the
    /// one-hot index's).
    fn split_first(&self, m: usize) -> (Tensor<2>, Tensor<2>) {
        let w = self.layers[0].weight.val();
        let [n, h] = w.dims();
        (w.clone().slice([0..n - m, 0..h]), w.slice([n - m..n, 0..h]))
    }

    /// The index's first-layer rows for m blocks of b rows, to add to their `[m, b, h]`
    /// product. A network whose W_e takes a gradient (an online one) gives the product of the
    /// rows' one-hots with W_e (`[m, b, h]`), so that W_e's gradient is that product's,
    /// `e^T·dZ`; an untracked one (a target network, a frozen critic) gives W_e itself as
    /// `[m, 1, h]`, broadcast over the rows — the same values (a one-hot row times W_e is
    /// W_e[k] exactly) without the `[m·b, m]` one-hots and their product.
    fn index_term(&self, m: usize, b: usize) -> Tensor<3> {
        let we = self.split_first(m).1;
        let h = we.dims()[1];
        if !we.is_tracked() {
            return we.reshape([m, 1, h]);
        }
        let mut e = vec![0.0f32; m * b * m];
        for k in 0..m {
            for r in 0..b {
                e[(k * b + r) * m + k] = 1.0;
            }
        }
        let rows = upload(e, m * b, m, &we.device()).matmul(we);
        rows.reshape([m, b, h])
    }

    /// The network from `z`, its first layer's product with the index added: the bias, the
    /// first layer's activation and the layers after it.
    fn rest_from(&self, z: Tensor<2>) -> Tensor<2> {
        let h = z.dims()[1];
        let z = match &self.layers[0].bias {
            Some(bias) => z.add(bias.val().reshape([1, h])),
            None => z,
        };
        let last = self.layers.len() - 1;
        let z = if last > 0 { relu(z) } else { z };
        self.layers
            .iter()
            .enumerate()
            .skip(1)
            .fold(z, |x, (k, layer)| {
                let y = layer.forward(x);
                if k < last { relu(y) } else { y }
            })
    }

    /// Soft update towards `online` (which may live on the autodiff device):
    /// `θ' ← (1 − tau)·θ' + tau·θ`. Parameter ids are kept.
    pub fn polyak_from(self, online: &Mlp, tau: f64) -> Mlp {
        let layers = self.layers.into_iter().zip(&online.layers);
        Mlp {
            layers: layers.map(|(t, o)| polyak_linear(t, o, tau)).collect(),
        }
    }

    /// Its layer widths: input, hidden layers, output.
    pub fn widths(&self) -> Vec<usize> {
        let mut w = vec![self.layers[0].weight.dims()[0]];
        w.extend(self.layers.iter().map(|l| l.weight.dims()[1]));
        w
    }

    /// The sum of every parameter, as a one-element tensor on the plain device: finite exactly
    /// when every parameter is (short of the sum overflowing).
    pub fn param_sum(&self) -> Tensor<1> {
        let mut parts = Vec::with_capacity(2 * self.layers.len());
        for l in &self.layers {
            linear_sums(l, &mut parts);
        }
        Tensor::cat(parts, 0).sum()
    }

    /// The squared global norm of this network's gradients in `grads` (before clipping), as a
    /// one-element tensor.
    pub fn grad_sq_norm(&self, grads: &GradientsParams) -> Tensor<1> {
        let mut parts = Vec::with_capacity(2 * self.layers.len());
        for l in &self.layers {
            linear_grad_sq(l, grads, &mut parts);
        }
        Tensor::cat(parts, 0).sum()
    }

    /// Every parameter value flattened in layer order (weights then bias), for comparisons.
    pub fn flat_params(&self) -> Vec<f32> {
        let mut out = Vec::new();
        for l in &self.layers {
            out.extend(
                l.weight
                    .val()
                    .into_data()
                    .try_to_vec::<f32>()
                    .expect("f32 weights"),
            );
            if let Some(b) = &l.bias {
                out.extend(b.val().into_data().try_to_vec::<f32>().expect("f32 bias"));
            }
        }
        out
    }
}

/// A layer's soft update towards `online`: `θ' ← (1 − tau)·θ' + tau·θ`, ids kept.
pub(crate) fn polyak_linear(t: Linear, o: &Linear, tau: f64) -> Linear {
    let mix = |t: Tensor<2>, o: Tensor<2>| t.mul_scalar(1.0 - tau).add(o.mul_scalar(tau));
    let ow = o.weight.val().inner();
    let weight = t.weight.map(|w| mix(w, ow));
    let bias = match (t.bias, &o.bias) {
        (Some(tb), Some(ob)) => {
            let obv = ob.val().inner();
            Some(tb.map(|b| mix(b.unsqueeze_dim(0), obv.unsqueeze_dim(0)).squeeze_dim(0)))
        }
        (tb, _) => tb,
    };
    Linear { weight, bias }
}

/// A layer's weight sum and bias sum, on the plain device, pushed onto `parts`.
pub(crate) fn linear_sums(l: &Linear, parts: &mut Vec<Tensor<1>>) {
    parts.push(l.weight.val().inner().sum());
    if let Some(b) = &l.bias {
        parts.push(b.val().inner().sum());
    }
}

/// A layer's squared gradient norms in `grads` (weight, then bias), pushed onto `parts`.
pub(crate) fn linear_grad_sq(l: &Linear, grads: &GradientsParams, parts: &mut Vec<Tensor<1>>) {
    if let Some(g) = grads.get::<2>(l.weight.id) {
        parts.push(g.square().sum());
    }
    if let Some(g) = l.bias.as_ref().and_then(|b| grads.get::<1>(b.id)) {
        parts.push(g.square().sum());
    }
}

/// Fill `out` with standard Gumbel noise `g = −ln(−ln u)`, `u ~ U(0, 1)`.
///
/// `u = (k + 1/2)·2⁻⁵²` for a random 52-bit `k` is transformed in f64: every such value is
/// exactly representable and lies strictly inside (0, 1), so `g` is always finite. (In f32, or
/// with 53 bits, the largest `u` rounds to 1 and gives `g = +inf`, which turns a softmax into
/// NaN.)
pub fn gumbel_noise(rng: &mut Pcg64, out: &mut [f32]) {
    for g in out {
        *g = gumbel_of(rng.next_u64() >> 12);
    }
}

/// The Gumbel value of 52 random bits `k`.
#[inline]
fn gumbel_of(k: u64) -> f32 {
    let u = (k as f64 + 0.5) * (1.0 / 4_503_599_627_370_496.0);
    (-(-u.ln()).ln()) as f32
}

/// Fill `out` with standard normal noise by the Box–Muller transform: each pair of values
/// from two uniforms, `u₁` in (0, 1) as in [`gumbel_noise`] (so `ln u₁` is finite) and `u₂`
/// in [0, 1): `√(−2 ln u₁)·(cos 2πu₂, sin 2πu₂)`.
pub fn normal_noise(rng: &mut Pcg64, out: &mut [f32]) {
    for pair in out.chunks_mut(2) {
        let u1 = ((rng.next_u64() >> 12) as f64 + 0.5) * (1.0 / 4_503_599_627_370_496.0);
        let u2 = rng.next_double();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        pair[0] = (r * c) as f32;
        if let Some(second) = pair.get_mut(1) {
            *second = (r * s) as f32;
        }
    }
}

/// What kind of noise a column of a noise block holds ([`fill_noise`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Noise {
    /// Standard Gumbel: one draw ([`gumbel_noise`]).
    Gumbel,
    /// Standard normal: two draws, `√(−2 ln u₁)·cos 2πu₂` (the cosine half of
    /// [`normal_noise`]'s pair, so each value is drawn on its own).
    Normal,
}

/// Fill the row-major block `out` (`[rows, kinds.len()]`) row by row, column `c` with noise of
/// kind `kinds[c]`. All-Gumbel columns give exactly [`gumbel_noise`] over the block.
pub fn fill_noise(rng: &mut Pcg64, out: &mut [f32], kinds: &[Noise]) {
    if kinds.iter().all(|k| *k == Noise::Gumbel) {
        return gumbel_noise(rng, out);
    }
    for row in out.chunks_mut(kinds.len()) {
        for (v, k) in row.iter_mut().zip(kinds) {
            *v = match k {
                Noise::Gumbel => gumbel_of(rng.next_u64() >> 12),
                Noise::Normal => {
                    let u1 =
                        ((rng.next_u64() >> 12) as f64 + 0.5) * (1.0 / 4_503_599_627_370_496.0);
                    let u2 = rng.next_double();
                    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
                }
            };
        }
    }
}

/// Gumbel-softmax sample `softmax((logits + g) / temperature)` over the last dimension.
///
/// # Shapes
/// `logits, noise: [.., actions]` → `[.., actions]`.
pub fn gumbel_softmax<const D: usize>(
    logits: Tensor<D>,
    noise: Tensor<D>,
    temperature: f64,
) -> Tensor<D> {
    let z = logits.add(noise);
    let z = if temperature == 1.0 {
        z
    } else {
        z.div_scalar(temperature)
    };
    softmax(z, D - 1)
}

/// [`gumbel_softmax`] applied to each segment of the action separately (`segments` sums to
/// the number of columns): one soft categorical per segment, concatenated (`mpe-spec.md`
/// §7.3). A single segment is exactly [`gumbel_softmax`].
///
/// # Shapes
/// `logits, noise: [.., actions]` → `[.., actions]`.
pub fn gumbel_softmax_segments<const D: usize>(
    logits: Tensor<D>,
    noise: Tensor<D>,
    temperature: f64,
    segments: &[usize],
) -> Tensor<D> {
    if segments.len() <= 1 {
        return gumbel_softmax(logits, noise, temperature);
    }
    let mut start = 0;
    let parts = segments
        .iter()
        .map(|&d| {
            let at = start;
            start += d;
            gumbel_softmax(
                logits.clone().narrow(D - 1, at, d),
                noise.clone().narrow(D - 1, at, d),
                temperature,
            )
        })
        .collect();
    Tensor::cat(parts, D - 1)
}

/// An agent's action from its actor's outputs under its [`ActionHead`]: the Gumbel-softmax
/// sample per segment (noise `gumbel`), or `tanh` of the outputs (the Gumbel noise unused: a
/// bounded head's actor is deterministic, its exploration noise is added when acting).
///
/// # Shapes
/// `logits, gumbel: [.., actions]` → `[.., actions]`.
pub fn head_action<const D: usize>(
    logits: Tensor<D>,
    gumbel: Tensor<D>,
    temperature: f64,
    head: &ActionHead,
) -> Tensor<D> {
    match head {
        ActionHead::Soft(segments) => {
            gumbel_softmax_segments(logits, gumbel, temperature, segments)
        }
        ActionHead::Hard(segments) => straight_through(
            gumbel_softmax_segments(logits, gumbel, temperature, segments),
            segments,
        ),
        ActionHead::Tanh => tanh(logits),
    }
}

/// Straight-through one-hots of soft categoricals: per segment the one-hot of its largest
/// entry in the forward pass, the soft values' gradient in the backward pass
/// (`soft + (hard − soft).detach()`).
///
/// # Shapes
/// `soft: [.., actions]` → `[.., actions]`.
pub fn straight_through<const D: usize>(soft: Tensor<D>, segments: &[usize]) -> Tensor<D> {
    let mut start = 0;
    let hard = segments
        .iter()
        .map(|&d| {
            let seg = soft.clone().narrow(D - 1, start, d);
            start += d;
            one_hot_of_max(seg)
        })
        .collect();
    let hard = Tensor::cat(hard, D - 1);
    soft.clone().add(hard.sub(soft).detach())
}

/// The one-hot of each row's largest entry over the last dimension (a greedy or Gumbel-max
/// choice as an action); on exact ties the first of them, as every host-side argmax of eamarl
/// breaks them (QMIX's ε-greedy `act`), so that a target values the action acting would take.
///
/// # Shapes
/// `x: [.., k]` → `[.., k]`.
pub fn one_hot_of_max<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let top = x.clone().max_dim(D - 1).expand(x.shape());
    let at_top = x.greater_equal(top).float();
    // the first entry at the top: the one where the running count of them reaches 1
    let first = at_top.clone().cumsum(D - 1).equal_elem(1.0).float();
    at_top.mul(first)
}

/// A host buffer uploaded as one tensor and cut back into its blocks in the order they were
/// written: one host→device transfer for all of an update's inputs.
pub struct Blocks {
    all: Tensor<1>,
    at: usize,
}

impl Blocks {
    pub fn upload(values: &[f32], device: &Device) -> Self {
        let all = Tensor::from_data(TensorData::new(values.to_vec(), [values.len()]), device);
        Self { all, at: 0 }
    }

    /// The next block: as many values as `shape` holds, in that shape.
    pub fn take<const D: usize>(&mut self, shape: [usize; D]) -> Tensor<D> {
        let len = shape.iter().product::<usize>();
        let t = self
            .all
            .clone()
            .slice(self.at..self.at + len)
            .reshape(shape);
        self.at += len;
        t
    }
}

/// Upload a host buffer as a `[rows, cols]` tensor.
pub fn upload(values: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(values, [rows, cols]), device)
}

/// Rows `o` with the one-hot index `(position, group size)` appended (a shared network's
/// input: the agent's index in its group after its own inputs), or `o` as it is.
pub fn with_index(o: Tensor<2>, index: Option<(usize, usize)>) -> Tensor<2> {
    let Some((p, g)) = index else { return o };
    let b = o.dims()[0];
    let mut e = vec![0.0f32; b * g];
    for r in 0..b {
        e[r * g + p] = 1.0;
    }
    let e = upload(e, b, g, &o.device());
    Tensor::cat(vec![o, e], 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An online network adds its index by the one-hots' product (W_e's gradient), a target
    /// or frozen one by broadcasting W_e[k]: the same bits either way.
    #[test]
    fn online_and_untracked_indexed_forwards_agree_bit_for_bit() {
        let (plain_dev, ad) = (Device::default(), Device::default().autodiff());
        let (b, n, m) = (4, 5, 3);
        let online = Mlp::new(&[n + m, 7, 2], &mut Pcg64::from_seed_u64(5), &ad);
        let plain = online.valid();
        assert!(online.layers[0].weight.val().is_tracked());
        assert!(!plain.layers[0].weight.val().is_tracked());
        let x = |rows: usize, dev: &Device| {
            let v = (0..rows * n).map(|i| (i as f32 * 0.37).cos()).collect();
            upload(v, rows, n, dev)
        };
        let fresh = |dev: &Device| -> Vec<(usize, Tensor<2>)> {
            let v = |k: usize| (0..b * 2).map(|i| (i + k) as f32 * 0.1 - 0.4).collect();
            (0..m).map(|k| (k, upload(v(k), b, 2, dev))).collect()
        };
        let bits = |t: Tensor<2>| -> Vec<u32> {
            let v = t.into_data().try_to_vec::<f32>().unwrap();
            v.iter().map(|f| f.to_bits()).collect()
        };
        let pairs = [
            (
                online.forward_stacked(x(m * b, &ad), m).inner(),
                plain.forward_stacked(x(m * b, &plain_dev), m),
            ),
            (
                online.forward_indexed_same(x(b, &ad), m).inner(),
                plain.forward_indexed_same(x(b, &plain_dev), m),
            ),
            (
                online
                    .forward_indexed_replacing(x(b, &ad), fresh(&ad))
                    .inner(),
                plain.forward_indexed_replacing(x(b, &plain_dev), fresh(&plain_dev)),
            ),
        ];
        for (k, (a, p)) in pairs.into_iter().enumerate() {
            assert_eq!(bits(a), bits(p), "forward {k}");
        }
    }

    #[test]
    fn indexed_forwards_are_the_network_on_the_inputs_with_their_one_hots() {
        let device = Device::default();
        let (b, n, m) = (4, 5, 3);
        let net = Mlp::new(&[n + m, 7, 2], &mut Pcg64::from_seed_u64(3), &device);
        let block = |k: usize| {
            let v: Vec<f32> = (0..b * n)
                .map(|i| ((i * 7 + k * 3) as f32 * 0.31).sin())
                .collect();
            upload(v, b, n, &device)
        };
        let want = |blocks: &[Tensor<2>]| {
            let rows: Vec<Tensor<2>> = blocks
                .iter()
                .enumerate()
                .map(|(k, x)| net.forward(with_index(x.clone(), Some((k, m)))))
                .collect();
            Tensor::cat(rows, 0)
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let close = |a: Vec<f32>, b: Vec<f32>| {
            a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5)
        };
        let blocks: Vec<Tensor<2>> = (0..m).map(block).collect();
        let got = net
            .forward_indexed(blocks.clone())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(close(got, want(&blocks)));
        let same = vec![block(0); m];
        let got = net
            .forward_indexed_same(block(0), m)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(close(got.clone(), want(&same)));
        // block k is block 0 with its columns k..k + 2 replaced
        let fresh = |k: usize| {
            let v: Vec<f32> = (0..b).flat_map(|r| [0.5 + (k + r) as f32, -1.0]).collect();
            upload(v, b, 2, &device)
        };
        let replaced: Vec<Tensor<2>> = (0..m)
            .map(|k| block(0).slice_assign([0..b, k..k + 2], fresh(k)))
            .collect();
        let got = net
            .forward_indexed_replacing(block(0), (0..m).map(|k| (k, fresh(k))).collect())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(close(got.clone(), want(&replaced)));
        assert!(!close(got, want(&same)), "the replacement changes the rows");
    }

    #[test]
    fn gumbel_noise_is_finite_even_at_the_extremes() {
        // the largest and smallest u the generator can produce
        for k in [u64::MAX >> 12, 0u64] {
            let g = gumbel_of(k);
            assert!(g.is_finite(), "k = {k} gives {g}");
        }
        let mut rng = Pcg64::from_seed_u64(0);
        let mut out = vec![0.0f32; 100_000];
        gumbel_noise(&mut rng, &mut out);
        assert!(out.iter().all(|g| g.is_finite()));
        let mean = out.iter().map(|&g| g as f64).sum::<f64>() / out.len() as f64;
        // the standard Gumbel mean is the Euler–Mascheroni constant
        assert!((mean - 0.5772).abs() < 0.02, "{mean}");
    }

    #[test]
    fn normal_noise_has_mean_zero_and_variance_one() {
        let mut rng = Pcg64::from_seed_u64(1);
        let mut out = vec![0.0f32; 100_001];
        normal_noise(&mut rng, &mut out);
        assert!(out.iter().all(|g| g.is_finite()));
        let n = out.len() as f64;
        let mean = out.iter().map(|&g| g as f64).sum::<f64>() / n;
        let var = out.iter().map(|&g| (g as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        // the tails of a normal: about 4.55% beyond 2σ
        let beyond = out.iter().filter(|g| g.abs() > 2.0).count() as f64 / n;
        assert!((beyond - 0.0455).abs() < 0.004, "{beyond}");
    }
}
