//! Butcher tableaux as data: the fixed-step methods and Dormand–Prince 5(4) with torchdiffeq's error weights and
//! dense-output midpoint weights.

/// An explicit Runge–Kutta tableau: stage `i` is evaluated at `t + c[i] h` and state
/// `y + h sum_j a[i][j] k_j`; the step is `y + h sum_i b[i] k_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tableau {
    /// Stage times (fractions of the step).
    pub c: &'static [f64],
    /// Stage weights, row `i` has `i` entries.
    pub a: &'static [&'static [f64]],
    /// Solution weights.
    pub b: &'static [f64],
}

/// Forward Euler.
pub const EULER: Tableau = Tableau { c: &[0.0], a: &[&[]], b: &[1.0] };

/// Explicit midpoint.
pub const MIDPOINT: Tableau = Tableau { c: &[0.0, 0.5], a: &[&[], &[0.5]], b: &[0.0, 1.0] };

/// The classic fourth-order Runge–Kutta method.
pub const RK4: Tableau = Tableau {
    c: &[0.0, 0.5, 0.5, 1.0],
    a: &[&[], &[0.5], &[0.0, 0.5], &[0.0, 0.0, 1.0]],
    b: &[1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
};

/// Dormand–Prince 5(4) (Dormand & Prince 1980; Shampine's dense output), with the weights torchdiffeq uses.
pub mod dopri5 {
    /// Stage times of stages 2..7 (stage 1 is the FSAL derivative at the step start).
    pub const ALPHA: [f64; 6] = [1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    /// Stage weights: row `i` combines stages `1..=i+1`.
    pub const BETA: [&[f64]; 6] = [
        &[1.0 / 5.0],
        &[3.0 / 40.0, 9.0 / 40.0],
        &[44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0],
        &[19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0],
        &[9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0],
        &[35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
    ];
    /// Fifth-order solution weights (equal to the last stage's: the method is FSAL).
    pub const C_SOL: [f64; 7] =
        [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
    /// Error weights: fifth- minus fourth-order solution weights.
    pub const C_ERROR: [f64; 7] = [
        35.0 / 384.0 - 1951.0 / 21600.0,
        0.0,
        500.0 / 1113.0 - 22642.0 / 50085.0,
        125.0 / 192.0 - 451.0 / 720.0,
        -2187.0 / 6784.0 - -12231.0 / 42400.0,
        11.0 / 84.0 - 649.0 / 6300.0,
        -1.0 / 60.0,
    ];
    /// Weights of the state at the step's midpoint, for the 4th-order dense output.
    pub const C_MID: [f64; 7] = [
        6025192743.0 / 30085553152.0 / 2.0,
        0.0,
        51252292925.0 / 65400821598.0 / 2.0,
        -2691868925.0 / 45128329728.0 / 2.0,
        187940372067.0 / 1594534317056.0 / 2.0,
        -1776094331.0 / 19743644256.0 / 2.0,
        11237099.0 / 235043384.0 / 2.0,
    ];
    /// The method's order (the step-size exponent is `1 / ORDER`).
    pub const ORDER: f64 = 5.0;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_consistent() {
        for t in [EULER, MIDPOINT, RK4] {
            assert!((t.b.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            for (i, row) in t.a.iter().enumerate() {
                assert_eq!(row.len(), i);
                assert!((row.iter().sum::<f64>() - t.c[i]).abs() < 1e-15);
            }
        }
        for (i, row) in dopri5::BETA.iter().enumerate() {
            assert!((row.iter().sum::<f64>() - dopri5::ALPHA[i]).abs() < 1e-14);
        }
        assert!(dopri5::C_ERROR.iter().sum::<f64>().abs() < 1e-15);
        assert_eq!(&dopri5::C_SOL[..6], dopri5::BETA[5]);
    }
}
