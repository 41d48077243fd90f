//! tanh through the logistic function, for speed.
//!
//! burn's flex backend computes `Tensor::tanh` with libm's scalar `tanhf` (about 11 ns per
//! element here) and its autodiff recomputes the forward value in the backward pass, so in the
//! PPO update (tanh MLPs, 2,048 × 10 rows per update) tanh took 85 % of the time (`perf` on
//! `ckmpilot-train bench`). Its logistic function runs on `expf` (about 3 ns per element), so
//! [`tanh`] computes `tanh(x) = 2·σ(2x) − 1` (the same function; 1 − 2σ(2x)'s rounding is at most a
//! few f32 ulps of 1, pinned by the test below). Exported graphs keep ONNX's `Tanh`: the two agree
//! within that rounding. Hand-written because burn has no faster tanh to choose.

use burn::prelude::Tensor;
use burn::tensor::activation::sigmoid;

/// `tanh(x)` elementwise, as `2·σ(2x) − 1` (see the module doc); differentiable like any
/// composition of burn ops.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    sigmoid(x.mul_scalar(2.0)).mul_scalar(2.0).sub_scalar(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::prelude::*;

    #[test]
    fn equals_libm_tanh_within_a_few_ulps_of_one_and_saturates() {
        let device = Device::flex();
        let xs: Vec<f32> = (-2000..=2000)
            .map(|i| i as f32 * 0.01)
            .chain([-1e30, -100.0, -1e-30, 0.0, 1e-30, 100.0, 1e30])
            .collect();
        let n = xs.len();
        let y = tanh(Tensor::<1>::from_data(
            TensorData::new(xs.clone(), [n]),
            &device,
        ));
        let y = y.into_data().as_slice::<f32>().expect("f32").to_vec();
        let worst = xs
            .iter()
            .zip(&y)
            .map(|(x, y)| (f64::from(*y) - f64::from(*x).tanh()).abs())
            .fold(0.0, f64::max);
        assert!(worst < 4.0 * f64::from(f32::EPSILON), "worst error {worst}");
        assert!(y.iter().all(|v| (-1.0..=1.0).contains(v)), "{y:?}");
        assert_eq!((y[n - 1], y[n - 7]), (1.0, -1.0));
    }

    #[test]
    fn its_gradient_is_one_minus_tanh_squared() {
        let device = Device::flex().autodiff();
        let xs: Vec<f32> = vec![-3.0, -0.5, 0.0, 0.25, 2.0];
        let x = Tensor::<1>::from_data(TensorData::new(xs.clone(), [5]), &device).require_grad();
        let grads = tanh(x.clone()).sum().backward();
        let g = x.grad(&grads).expect("a gradient");
        let g = g.into_data().as_slice::<f32>().expect("f32").to_vec();
        for (x, g) in xs.iter().zip(g) {
            let want = 1.0 - f64::from(*x).tanh().powi(2);
            assert!((f64::from(g) - want).abs() < 1e-6, "x {x}: {g} vs {want}");
        }
    }
}
