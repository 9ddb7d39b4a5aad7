//! Intrinsic Euler angles in the six Tait–Bryan orders that BVH channels can spell.

use std::fmt;
use std::str::FromStr;

use super::{Mat3, Real, axis_rotation, mat_mul, transpose};

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
}

impl Axis {
    /// 0, 1, 2 for x, y, z.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The axis with index 0, 1 or 2.
    pub fn from_index(i: usize) -> Option<Axis> {
        [Axis::X, Axis::Y, Axis::Z].get(i).copied()
    }

    /// `'X'`, `'Y'` or `'Z'`.
    pub fn letter(self) -> char {
        ['X', 'Y', 'Z'][self.index()]
    }
}

/// The order in which three intrinsic rotations are applied: `Zyx` means `Rz(a) * Ry(b) * Rx(c)`, which is
/// what a BVH joint with `CHANNELS ... Zrotation Yrotation Xrotation` means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub enum EulerOrder {
    Xyz,
    Xzy,
    Yxz,
    Yzx,
    Zxy,
    Zyx,
}

impl EulerOrder {
    /// All six orders.
    pub const ALL: [EulerOrder; 6] = [
        EulerOrder::Xyz,
        EulerOrder::Xzy,
        EulerOrder::Yxz,
        EulerOrder::Yzx,
        EulerOrder::Zxy,
        EulerOrder::Zyx,
    ];

    /// The three axes, in application order.
    pub fn axes(self) -> [Axis; 3] {
        use Axis::{X, Y, Z};
        match self {
            EulerOrder::Xyz => [X, Y, Z],
            EulerOrder::Xzy => [X, Z, Y],
            EulerOrder::Yxz => [Y, X, Z],
            EulerOrder::Yzx => [Y, Z, X],
            EulerOrder::Zxy => [Z, X, Y],
            EulerOrder::Zyx => [Z, Y, X],
        }
    }

    /// The order whose axes are `axes`, if they are a permutation of x, y, z.
    pub fn from_axes(axes: [Axis; 3]) -> Option<EulerOrder> {
        EulerOrder::ALL.into_iter().find(|o| o.axes() == axes)
    }

    /// +1 for the cyclic orders (XYZ, YZX, ZXY), -1 for the others.
    fn parity(self) -> f64 {
        match self {
            EulerOrder::Xyz | EulerOrder::Yzx | EulerOrder::Zxy => 1.0,
            _ => -1.0,
        }
    }
}

impl fmt::Display for EulerOrder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [a, b, c] = self.axes();
        write!(f, "{}{}{}", a.letter(), b.letter(), c.letter())
    }
}

impl FromStr for EulerOrder {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let mut axes = [Axis::X; 3];
        let chars: Vec<char> = s.chars().collect();
        if chars.len() != 3 {
            return Err(format!("Euler order {s:?}: expected three letters such as ZXY"));
        }
        for (slot, ch) in axes.iter_mut().zip(chars) {
            *slot = match ch.to_ascii_uppercase() {
                'X' => Axis::X,
                'Y' => Axis::Y,
                'Z' => Axis::Z,
                _ => return Err(format!("Euler order {s:?}: {ch:?} is not an axis")),
            };
        }
        EulerOrder::from_axes(axes).ok_or_else(|| format!("Euler order {s:?} repeats an axis"))
    }
}

/// `R = R_a(angles[0]) * R_b(angles[1]) * R_c(angles[2])` for `order = abc` (radians).
pub fn euler_to_matrix<F: Real>(order: EulerOrder, angles: [F; 3]) -> Mat3<F> {
    let [a, b, c] = order.axes();
    mat_mul(
        &mat_mul(&axis_rotation(a, angles[0]), &axis_rotation(b, angles[1])),
        &axis_rotation(c, angles[2]),
    )
}

/// Angles `[a, b, c]` with `euler_to_matrix(order, [a, b, c]) == m`; the middle angle lies in [-π/2, π/2],
/// the others in [-π, π]. At gimbal lock (middle angle ±π/2, where only `a ± c` is defined) the first angle is 0.
///
/// The first two angles come from the matrix entries that stay well conditioned, the third from the matrix with
/// the first rotation taken off, so that the round trip is accurate to rounding even next to gimbal lock.
pub fn matrix_to_euler<F: Real>(order: EulerOrder, m: &Mat3<F>) -> [F; 3] {
    let [ai, _, _] = order.axes();
    let [i, j, k] = order.axes().map(|a| a.index());
    let s = F::c(order.parity());
    // m[i][k] = s sin b;  (m[k][k], m[j][k]) = cos b (cos a, -s sin a).
    let cb = m[i][i].hypot(m[i][j]);
    let b = (s * m[i][k]).atan2(cb);
    let a = if cb > F::c(8.0) * F::epsilon() { (-s * m[j][k]).atan2(m[k][k]) } else { F::zero() };
    // n = R_i(a)^T m = R_j(b) R_k(c); its row j is row j of R_k(c): (n[j][i], n[j][j]) = (s sin c, cos c).
    let n = mat_mul(&transpose(&axis_rotation(ai, a)), m);
    let c = (s * n[j][i]).atan2(n[j][j]);
    [a, b, c]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_orders() {
        for o in EulerOrder::ALL {
            assert_eq!(o.to_string().parse::<EulerOrder>(), Ok(o));
        }
        assert!("XXY".parse::<EulerOrder>().is_err());
        assert!("XY".parse::<EulerOrder>().is_err());
        assert_eq!("zxy".parse::<EulerOrder>(), Ok(EulerOrder::Zxy));
    }

    #[test]
    fn single_axis_matches_axis_rotation() {
        let m = euler_to_matrix(EulerOrder::Zxy, [0.3_f64, 0.0, 0.0]);
        assert_eq!(m, axis_rotation(Axis::Z, 0.3));
    }
}
