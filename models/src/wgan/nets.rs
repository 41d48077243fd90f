//! The generator and the critic (burn MLPs), and the three ways to keep the critic Lipschitz.
//!
//! - **clip** (the paper's Algorithm 1): every critic weight and bias clamped to ±c after each
//!   critic step ([`Mlp::clipped`]).
//! - **spectral** normalisation (Miyato et al. 2018): each layer's weight divided by its largest
//!   singular value σ, estimated by one power iteration per critic step with persistent vectors
//!   ([`Spectral`]); u and v are constants, the gradient flows through σ = vᵀWu as in PyTorch's
//!   `spectral_norm`.
//! - **gp** (WGAN-GP, Gulrajani et al. 2017): the penalty needs ∇ₓD, and its gradient w.r.t. the
//!   weights is a second derivative, which burn 0.22's tape cannot take. For an MLP critic with
//!   LeakyReLU the input gradient has a closed form ([`input_gradient`]):
//!   `∇ₓD = (((w_L ⊙ m_{L−1})·W_{L−1}ᵀ ⊙ …) ⊙ m₁)·W₁ᵀ` with the activation slopes `m_l` held as
//!   constants (their derivative is 0 almost everywhere), so the penalty is an ordinary forward
//!   expression in the weights and one first-order backward pass differentiates it. Hand-written
//!   because no crate provides it for burn; tested against finite differences and burn's own
//!   first-order input gradient.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{leaky_relu, relu};
use serde::{Deserialize, Serialize};

use crate::activation::tanh;

/// Slope of the critic's LeakyReLU (CTGAN's and WGAN-GP's choice).
pub const LEAKY_SLOPE: f64 = 0.2;

/// How the critic is kept 1-Lipschitz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Lipschitz {
    /// Weight clipping to ±`c` (the paper: c = 0.01).
    Clip { c: f32 },
    /// Spectral normalisation of every critic layer.
    Spectral,
    /// Two-sided gradient penalty `λ·(‖∇D(x̂)‖ − 1)²` (WGAN-GP: λ = 10).
    Gp { lambda: f32 },
}

impl Lipschitz {
    pub fn name(&self) -> &'static str {
        match self {
            Lipschitz::Clip { .. } => "clip",
            Lipschitz::Spectral => "spectral",
            Lipschitz::Gp { .. } => "gp",
        }
    }
}

/// A plain MLP: `layers[..n−1]` hidden (activation chosen by the user), `layers[n−1]` linear.
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
}

impl Mlp {
    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, device: &Device) -> Self {
        let mut dims = vec![d_in];
        dims.extend_from_slice(hidden);
        dims.push(d_out);
        Mlp {
            layers: dims
                .windows(2)
                .map(|w| LinearConfig::new(w[0], w[1]).init(device))
                .collect(),
        }
    }

    /// Every weight and bias clamped to ±`c` (new leaves, same parameter ids).
    pub fn clipped(self, c: f32) -> Self {
        let clamp = |t: Tensor<2>| {
            let rg = t.is_require_grad();
            t.clamp(-c, c).detach().set_require_grad(rg)
        };
        Mlp {
            layers: self
                .layers
                .into_iter()
                .map(|mut l| {
                    l.weight = l.weight.map(clamp);
                    l.bias = l.bias.map(|b| {
                        b.map(|t| {
                            let rg = t.is_require_grad();
                            t.clamp(-c, c).detach().set_require_grad(rg)
                        })
                    });
                    l
                })
                .collect(),
        }
    }

    /// The layers' (weight `[d_in, d_out]`, bias `[d_out]`), each weight divided by its σ
    /// estimate when `spectral` is given.
    pub fn effective(&self, spectral: Option<&Spectral>) -> Vec<(Tensor<2>, Tensor<1>)> {
        self.layers
            .iter()
            .enumerate()
            .map(|(k, l)| {
                let w = l.weight.val();
                let [d_in, d_out] = w.dims();
                let b = match &l.bias {
                    Some(b) => b.val(),
                    None => Tensor::zeros([d_out], &w.device()),
                };
                match spectral {
                    Some(s) => {
                        let sigma = s.sigma(k, w.clone());
                        (w / sigma.expand([d_in, d_out]), b)
                    }
                    None => (w, b),
                }
            })
            .collect()
    }
}

fn affine(x: Tensor<2>, w: &Tensor<2>, b: &Tensor<1>) -> Tensor<2> {
    x.matmul(w.clone()) + b.clone().unsqueeze_dim::<2>(0)
}

/// The critic `D(x)` of the effective layers: LeakyReLU hidden layers, linear head; `[n, 1]`.
pub fn critic_forward(layers: &[(Tensor<2>, Tensor<1>)], x: Tensor<2>) -> Tensor<2> {
    let mut h = x;
    for (k, (w, b)) in layers.iter().enumerate() {
        h = affine(h, w, b);
        if k + 1 < layers.len() {
            h = leaky_relu(h, LEAKY_SLOPE);
        }
    }
    h
}

/// `∇ₓD(x)`, `[n, d]`, in closed form: the backward recursion of the MLP with the activation
/// slopes at `x` as constants. Differentiable in the weights (first order).
pub fn input_gradient(layers: &[(Tensor<2>, Tensor<1>)], x: Tensor<2>) -> Tensor<2> {
    let [n, _] = x.dims();
    // Forward, keeping the slope masks m_l = φ′(a_l) (constants).
    let mut masks = vec![];
    let mut h = x.detach();
    for (w, b) in &layers[..layers.len() - 1] {
        let a = affine(h, &w.clone().detach(), &b.clone().detach());
        let positive = a.clone().greater_elem(0.0).float();
        masks.push(
            positive
                .mul_scalar(1.0 - LEAKY_SLOPE)
                .add_scalar(LEAKY_SLOPE),
        );
        h = leaky_relu(a, LEAKY_SLOPE);
    }
    let (w_head, _) = &layers[layers.len() - 1];
    let [d_last, _] = w_head.dims();
    // G_{L−1} = 1·w_Lᵀ, then G_{l−1} = (G_l ⊙ M_l)·W_lᵀ.
    let mut g = w_head.clone().transpose().expand([n, d_last]);
    for (k, mask) in masks.iter().enumerate().rev() {
        g = (g * mask.clone()).matmul(layers[k].0.clone().transpose());
    }
    g
}

/// The penalty `λ·mean_i (‖∇D(x̂_i)‖ − 1)²`, a scalar tensor.
pub fn gradient_penalty(
    layers: &[(Tensor<2>, Tensor<1>)],
    x_hat: Tensor<2>,
    lambda: f32,
) -> Tensor<1> {
    let g = input_gradient(layers, x_hat);
    let norm = g.square().sum_dim(1).add_scalar(1e-12).sqrt();
    norm.sub_scalar(1.0).square().mean().mul_scalar(lambda)
}

/// Iterations when spectral normalisation starts.
pub const INITIAL_POWER_ITERATIONS: usize = 30;

/// Width of the tracked singular subspace (see [`Spectral`]).
pub const SPECTRAL_BLOCK: usize = 4;

/// Persistent singular-vector estimates of each critic layer, for burn's `[d_in, d_out]` weight
/// `B` (the matrix `W = Bᵀ`): the top singular pair (`u`: `[d_out, 1]`, `v`: `[d_in, 1]`) as
/// constants of the graph, so that `σ̂ = vᵀBu` carries the gradient.
///
/// Not PyTorch's single-vector power iteration: training a normalised critic flattens the top of
/// each layer's spectrum (measured here: the first two singular values of a 32×32 layer within
/// 5 %), where one vector converges as slowly as `(σ₂/σ₁)²` per step and the optimiser grows the
/// directions it does not see — the normalised layer's norm drifted to 1.08–1.33. A block of
/// [`SPECTRAL_BLOCK`] vectors with a Rayleigh–Ritz step converges at `(σ₅/σ₁)²` and resolves a
/// near-degenerate top exactly. Hand-written (nalgebra QR and SVD of a 4×4 matrix) because burn
/// has neither.
#[derive(Debug, Clone)]
pub struct Spectral {
    /// Per layer, an orthonormal `d_out × k` basis of the tracked right subspace.
    basis: Vec<nalgebra::DMatrix<f64>>,
    u: Vec<Tensor<2>>,
    v: Vec<Tensor<2>>,
}

fn host_matrix(t: Tensor<2>) -> nalgebra::DMatrix<f64> {
    let [r, c] = t.dims();
    let data = t.into_data();
    let v: Vec<f64> = data
        .as_slice::<f32>()
        .unwrap_or(&[])
        .iter()
        .map(|x| f64::from(*x))
        .collect();
    nalgebra::DMatrix::from_row_slice(r, c, &v)
}

fn column_tensor(v: &nalgebra::DVector<f64>, device: &Device) -> Tensor<2> {
    let data: Vec<f32> = v.iter().map(|x| *x as f32).collect();
    Tensor::from_data(TensorData::new(data, [v.len(), 1]), device)
}

impl Spectral {
    /// A random basis per layer, from `seed`, iterated to convergence.
    pub fn new(mlp: &Mlp, seed: u64, device: &Device) -> Self {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut s = Spectral {
            basis: vec![],
            u: vec![],
            v: vec![],
        };
        for l in &mlp.layers {
            let [d_in, d_out] = l.weight.val().dims();
            let k = SPECTRAL_BLOCK.min(d_out).min(d_in);
            let q = nalgebra::DMatrix::from_fn(d_out, k, |_, _| rng.random::<f64>() - 0.5);
            s.basis.push(q.qr().q());
            s.u.push(Tensor::zeros([d_out, 1], device));
            s.v.push(Tensor::zeros([d_in, 1], device));
        }
        for _ in 0..INITIAL_POWER_ITERATIONS {
            s.iterate(mlp);
        }
        s
    }

    /// One block iteration per layer, `P = orth(B·Q)`, `Q = orth(Bᵀ·P)`, then the top singular
    /// pair of `Pᵀ·B·Q` lifted back (no gradient).
    pub fn iterate(&mut self, mlp: &Mlp) {
        for (k, l) in mlp.layers.iter().enumerate() {
            let w = l.weight.val();
            let device = w.device();
            let b = host_matrix(w.detach());
            let p = (&b * &self.basis[k]).qr().q();
            let q = (b.transpose() * &p).qr().q();
            let small = p.transpose() * &b * &q;
            let svd = small.svd(true, true);
            let top = svd.singular_values.imax();
            let (Some(lu), Some(rv)) = (svd.u, svd.v_t) else {
                continue;
            };
            let v_in = &p * lu.column(top);
            let u_out = &q * rv.row(top).transpose();
            self.v[k] = column_tensor(&v_in, &device);
            self.u[k] = column_tensor(&u_out, &device);
            self.basis[k] = q;
        }
    }

    /// σ estimate of layer `k`, `vᵀ B u` (`[1, 1]`), differentiable in `w`.
    pub fn sigma(&self, k: usize, w: Tensor<2>) -> Tensor<2> {
        let dev = w.device();
        let u = self.u[k].clone().to_device(&dev);
        let v = self.v[k].clone().to_device(&dev);
        v.transpose().matmul(w).matmul(u)
    }
}

/// The generator: `z` (and the condition) → ReLU hidden layers → output, tanh on the columns of
/// `tanh_mask` (1.0) and linear on the rest.
#[derive(Module, Debug)]
pub struct Generator {
    pub(crate) mlp: Mlp,
}

impl Generator {
    pub fn new(d_in: usize, hidden: &[usize], d_out: usize, device: &Device) -> Self {
        Generator {
            mlp: Mlp::new(d_in, hidden, d_out, device),
        }
    }

    /// `[n, d_in]` → `[n, d_out]`; `tanh_mask[j]` says whether output `j` passes through tanh.
    pub fn forward(&self, x: Tensor<2>, tanh_mask: &[bool]) -> Tensor<2> {
        let n_layers = self.mlp.layers.len();
        let mut h = x;
        for (k, l) in self.mlp.layers.iter().enumerate() {
            h = l.forward(h);
            if k + 1 < n_layers {
                h = relu(h);
            }
        }
        if !tanh_mask.iter().any(|t| *t) {
            return h;
        }
        let [n, d] = h.dims();
        let dev = h.device();
        let m: Vec<f32> = tanh_mask.iter().map(|t| f32::from(u8::from(*t))).collect();
        let m = Tensor::<2>::from_data(TensorData::new(m, [1, d]), &dev).expand([n, d]);
        let one_minus = m.clone().neg().add_scalar(1.0);
        tanh(h.clone()) * m + h * one_minus
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to_vec(t: Tensor<2>) -> Vec<f32> {
        t.into_data().as_slice::<f32>().expect("f32").to_vec()
    }

    fn critic(seed: u64, device: &Device) -> Mlp {
        crate::seeded::seeded(device, seed, || Mlp::new(3, &[16, 8], 1, device))
    }

    #[test]
    fn the_closed_form_input_gradient_matches_finite_differences_and_autodiff() {
        let device = Device::flex();
        let net = critic(5, &device);
        let layers = net.effective(None);
        let x: Vec<f32> = vec![0.3, -0.7, 0.1, -0.2, 0.5, 0.9, 1.2, 0.0, -1.1];
        let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [3, 3]), &device);
        let g = to_vec(input_gradient(&layers, xt.clone()));
        let d = |v: &[f32]| -> Vec<f32> {
            to_vec(critic_forward(
                &layers,
                Tensor::from_data(TensorData::new(v.to_vec(), [3, 3]), &device),
            ))
        };
        let h = 1e-3f32;
        for i in 0..9 {
            let (mut p, mut m) = (x.clone(), x.clone());
            p[i] += h;
            m[i] -= h;
            let fd = (d(&p)[i / 3] - d(&m)[i / 3]) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 2e-3,
                "x[{i}]: fd {fd}, closed form {}",
                g[i]
            );
        }
        // burn's own (first-order) gradient of ΣD w.r.t. the input.
        let ad = Device::flex().autodiff();
        let net_ad = critic(5, &ad);
        let xa = Tensor::<2>::from_data(TensorData::new(x, [3, 3]), &ad).require_grad();
        let grads = critic_forward(&net_ad.effective(None), xa.clone())
            .sum()
            .backward();
        let auto = xa.grad(&grads).expect("input gradient");
        for (a, b) in to_vec(auto).iter().zip(&g) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn the_gradient_penalty_differentiates_in_the_weights_like_finite_differences() {
        // ∂GP/∂W by one first-order backward pass vs a central difference on one weight.
        let ad = Device::flex().autodiff();
        let net = critic(9, &ad);
        let x: Vec<f32> = vec![0.4, -0.3, 0.8, -0.9, 0.2, 0.1];
        let xt = || Tensor::<2>::from_data(TensorData::new(x.clone(), [2, 3]), &ad);
        let gp = gradient_penalty(&net.effective(None), xt(), 10.0);
        let grads = gp.backward();
        let w0 = net.layers[0].weight.val();
        let analytic = to_vec(w0.grad(&grads).expect("grad"));
        let base = to_vec(net.layers[0].weight.val().detach());
        let eval = |k: usize, delta: f32| -> f32 {
            let mut w = base.clone();
            w[k] += delta;
            let mut layers = net.effective(None);
            layers[0].0 = Tensor::from_data(TensorData::new(w, [3, 16]), &ad);
            gradient_penalty(&layers, xt(), 10.0)
                .into_data()
                .as_slice::<f32>()
                .expect("f32")[0]
        };
        let h = 1e-3;
        for k in [0usize, 7, 20, 47] {
            let fd = (eval(k, h) - eval(k, -h)) / (2.0 * h);
            assert!(
                (fd - analytic[k]).abs() < 2e-2 * (1.0 + fd.abs()),
                "weight {k}: fd {fd}, backward {}",
                analytic[k]
            );
        }
    }

    #[test]
    fn the_block_iteration_finds_each_layers_largest_singular_value() {
        let device = Device::flex();
        let net = critic(2, &device);
        let mut s = Spectral::new(&net, 1, &device);
        for _ in 0..50 {
            s.iterate(&net);
        }
        for (k, l) in net.layers.iter().enumerate() {
            let [r, c] = l.weight.val().dims();
            let w = to_vec(l.weight.val());
            let m = nalgebra::DMatrix::from_row_slice(
                r,
                c,
                &w.iter().map(|v| f64::from(*v)).collect::<Vec<_>>(),
            );
            let true_sigma = m.singular_values().max();
            let est = f64::from(to_vec(s.sigma(k, l.weight.val()))[0]);
            assert!(
                (est - true_sigma).abs() < 1e-3 * true_sigma,
                "layer {k}: {est} vs {true_sigma}"
            );
        }
    }

    #[test]
    fn clipping_keeps_every_parameter_within_the_bound_after_each_step() {
        let within = |net: &Mlp, c: f32| {
            net.layers.iter().all(|l| {
                let b = to_vec(l.bias.as_ref().expect("bias").val().unsqueeze_dim::<2>(0));
                to_vec(l.weight.val())
                    .iter()
                    .chain(&b)
                    .all(|v| v.abs() <= c)
            })
        };
        let device = Device::flex();
        assert!(
            !within(&critic(3, &device), 0.01),
            "the initial weights exceed 0.01"
        );
        assert!(within(&critic(3, &device).clipped(0.01), 0.01));
        let mut steps = 0;
        critic_estimate(Lipschitz::Clip { c: 0.01 }, 1.5, 100, |net, _| {
            assert!(within(net, 0.01), "step {steps}");
            steps += 1;
        });
        assert_eq!(steps, 100);
    }

    /// Trains only a critic between N((shift, 0), I) and N(0, I) samples; returns its
    /// Wasserstein estimate over the last 50 steps (the true W₁ is |shift|). `after_step` sees
    /// the critic after every step.
    fn critic_estimate(
        lipschitz: Lipschitz,
        shift: f32,
        steps: usize,
        mut after_step: impl FnMut(&Mlp, Option<&Spectral>),
    ) -> f64 {
        use burn::optim::{AdamConfig, GradientsParams};
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let ad = Device::flex().autodiff();
        let mut net = crate::seeded::seeded(&ad, 4, || Mlp::new(2, &[32, 32], 1, &ad));
        let mut spectral =
            matches!(lipschitz, Lipschitz::Spectral).then(|| Spectral::new(&net, 1, &ad));
        let mut opt = AdamConfig::new().with_beta_1(0.5).with_beta_2(0.9).init();
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let batch = |rng: &mut rand::rngs::StdRng, dx: f32| -> Tensor<2> {
            let v: Vec<f32> = (0..512)
                .map(|k| {
                    Distribution::<f32>::sample(&StandardNormal, rng)
                        + if k % 2 == 0 { dx } else { 0.0 }
                })
                .collect();
            Tensor::from_data(TensorData::new(v, [256, 2]), &ad)
        };
        let mut estimate = 0.0;
        for step in 0..steps {
            let (p, q) = (batch(&mut rng, shift), batch(&mut rng, 0.0));
            if let Some(s) = spectral.as_mut() {
                s.iterate(&net);
            }
            let layers = net.effective(spectral.as_ref());
            let w = critic_forward(&layers, p.clone()).mean()
                - critic_forward(&layers, q.clone()).mean();
            if step + 50 >= steps {
                estimate +=
                    f64::from(w.clone().into_data().as_slice::<f32>().expect("f32")[0]) / 50.0;
            }
            let mut loss = w.neg();
            if let Lipschitz::Gp { lambda } = lipschitz {
                let eps: Vec<f32> = (0..256)
                    .map(|_| rand::Rng::random::<f32>(&mut rng))
                    .collect();
                let eps =
                    Tensor::<2>::from_data(TensorData::new(eps, [256, 1]), &ad).expand([256, 2]);
                let x_hat = p * eps.clone() + q * eps.neg().add_scalar(1.0);
                loss = loss + gradient_penalty(&layers, x_hat, lambda);
            }
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = opt.step(1e-3, net, grads);
            if let Lipschitz::Clip { c } = lipschitz {
                net = net.clipped(c);
            }
            after_step(&net, spectral.as_ref());
        }
        estimate
    }

    #[test]
    fn a_critic_alone_estimates_a_known_wasserstein_distance() {
        // N(0, I) vs N((1.5, 0), I): W₁ = 1.5. A gradient-penalty critic gets close to it,
        // (the soft two-sided penalty lets it overshoot a little), a spectrally normalised one
        // stays below it (its bound is loose).
        let gp = critic_estimate(Lipschitz::Gp { lambda: 10.0 }, 1.5, 600, |_, _| {});
        assert!((1.2..1.75).contains(&gp), "gp estimate {gp}");
        // Every spectrally normalised layer's largest singular value stays ≤ 1 after every
        // step, up to the drift of the one optimiser step (Adam, lr 1e-3) taken since the last
        // iteration. (PyTorch's single-vector iteration drifted to 1.33 on this run.)
        let mut worst: f64 = 0.0;
        let sn = critic_estimate(Lipschitz::Spectral, 1.5, 600, |net, s| {
            for (w, _) in net.effective(s) {
                let [r, c] = w.dims();
                let v: Vec<f64> = to_vec(w).iter().map(|x| f64::from(*x)).collect();
                let m = nalgebra::DMatrix::from_row_slice(r, c, &v);
                let sv = m.singular_values().max();
                worst = worst.max(sv);
            }
        });
        assert!(worst <= 1.05, "largest singular value {worst}");
        assert!((0.5..1.6).contains(&sn), "spectral estimate {sn}");
    }
}
