//! Causal signal filters at the sample rate, for signals a robot's firmware filters itself.

use crate::error::{Error, Result};

/// First-order low-pass along the rows of a row-major (rows x cols) signal: per column
/// y <- y + alpha * (x_k - y) for every row k, starting from y = x_0, into `out`. Plain f64
/// arithmetic in that order (Rust never fuses it into FMA), so the result is the same bits
/// as the same recurrence written in numpy or on Python floats.
pub fn lowpass_first_order(x: &[f64], cols: usize, alpha: f64, out: &mut [f64]) -> Result<()> {
    if cols == 0 || !x.len().is_multiple_of(cols) {
        return Err(Error::Input(format!("lowpass: {} values are not rows of {cols} columns", x.len())));
    }
    if out.len() != x.len() {
        return Err(Error::Shape { what: "lowpass output".into(), expected: x.len(), got: out.len() });
    }
    if !alpha.is_finite() {
        return Err(Error::NonFinite("lowpass alpha".into()));
    }
    let rows = x.len() / cols;
    if rows == 0 {
        return Ok(());
    }
    for j in 0..cols {
        let mut y = x[j];
        for k in 0..rows {
            let i = k * cols + j;
            y += alpha * (x[i] - y);
            out[i] = y;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_the_recurrence_and_rejects_ragged_input() {
        let x = [1.0, -2.0, 3.0, 0.0, 5.0, 4.0];
        let mut out = [0.0; 6];
        lowpass_first_order(&x, 2, 0.5, &mut out).unwrap();
        // column 0: 1, 1 + 0.5 (3 - 1) = 2, 2 + 0.5 (5 - 2) = 3.5
        assert_eq!([out[0], out[2], out[4]], [1.0, 2.0, 3.5]);
        // column 1: -2, -2 + 0.5 (0 + 2) = -1, -1 + 0.5 (4 + 1) = 1.5
        assert_eq!([out[1], out[3], out[5]], [-2.0, -1.0, 1.5]);
        assert!(lowpass_first_order(&x, 4, 0.5, &mut out).is_err());
        assert!(lowpass_first_order(&x, 2, f64::NAN, &mut out).is_err());
    }
}
