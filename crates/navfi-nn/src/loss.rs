//! Losses: value and gradient with respect to the prediction, averaged over the elements.

/// Mean squared error `mean((p - t)^2)` and its gradient into `grad`.
pub fn mse(prediction: &[f32], target: &[f32], grad: &mut [f32]) -> f32 {
    let n = prediction.len().max(1) as f32;
    let mut total = 0.0;
    for ((g, &p), &t) in grad.iter_mut().zip(prediction).zip(target) {
        let d = p - t;
        total += d * d;
        *g = 2.0 * d / n;
    }
    total / n
}

/// Huber loss with threshold `delta` (quadratic within it, linear beyond), mean over the
/// elements, and its gradient into `grad`: the DQN loss of the paper's agents.
pub fn huber(prediction: &[f32], target: &[f32], delta: f32, grad: &mut [f32]) -> f32 {
    let n = prediction.len().max(1) as f32;
    let mut total = 0.0;
    for ((g, &p), &t) in grad.iter_mut().zip(prediction).zip(target) {
        let d = p - t;
        if d.abs() <= delta {
            total += 0.5 * d * d;
            *g = d / n;
        } else {
            total += delta * (d.abs() - 0.5 * delta);
            *g = delta * d.signum() / n;
        }
    }
    total / n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn losses_by_hand() {
        let mut g = [0.0; 2];
        assert_eq!(mse(&[1.0, 3.0], &[0.0, 1.0], &mut g), 2.5);
        assert_eq!(g, [1.0, 2.0]);
        assert_eq!(
            huber(&[0.5, 3.0], &[0.0, 0.0], 1.0, &mut g),
            (0.125 + 2.5) / 2.0
        );
        assert_eq!(g, [0.25, 0.5]);
    }
}
