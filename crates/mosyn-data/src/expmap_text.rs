//! The expmap text form of the motion-prediction benchmarks (Martinez et al. 2017; the CMU set of Li et al.
//! 2018): one frame per line, comma-separated, 3 root-position values then 3 exponential-map values per joint.

use std::path::Path;

use ndarray::Array2;

use crate::error::{Error, ParseError, Result};
use crate::text::{parse_finite, read_text};

/// Parses expmap rows. Every row must have as many values as the first, and that count must be 3 + 3 * joints.
pub fn parse_expmap_text(text: &str) -> Result<Array2<f64>, ParseError> {
    let mut values = Vec::new();
    let mut width = None;
    let mut rows = 0;
    for (i, raw) in text.split('\n').enumerate() {
        let no = i + 1;
        let line = raw.strip_suffix('\r').unwrap_or(raw);
        if line.trim().is_empty() {
            continue;
        }
        let before = values.len();
        let mut col = 1;
        for (k, field) in line.split(',').enumerate() {
            let tok = field.trim();
            let v = parse_finite(tok).map_err(|why| {
                let shown = if tok.is_empty() { "an empty field".to_string() } else { format!("'{tok}'") };
                let why = if tok.is_empty() { "" } else { why };
                ParseError::new(
                    no,
                    col,
                    format!("value {} of row {}: {shown} {why}", k + 1, rows + 1).trim_end().to_string(),
                )
            })?;
            values.push(v);
            col += field.len() + 1;
        }
        let got = values.len() - before;
        match width {
            None => {
                if got < 6 || (got - 3) % 3 != 0 {
                    return Err(ParseError::new(
                        no,
                        0,
                        format!(
                            "row 1 has {got} values; expmap rows hold 3 root positions + 3 per joint (117 for CMU, 99 for Human3.6M)"
                        ),
                    ));
                }
                width = Some(got);
            }
            Some(w) if w != got => {
                return Err(ParseError::new(
                    no,
                    0,
                    format!("row {} has {got} values, row 1 has {w}", rows + 1),
                ));
            }
            Some(_) => {}
        }
        rows += 1;
    }
    let width = width.ok_or_else(|| ParseError::new(1, 0, "no rows"))?;
    Array2::from_shape_vec((rows, width), values).map_err(|e| ParseError::new(1, 0, format!("shape: {e}")))
}

/// Reads an expmap `.txt` or `.txt.gz` file.
pub fn read_expmap_text(path: &Path) -> Result<Array2<f64>> {
    let text = read_text(path)?;
    parse_expmap_text(&text).map_err(|e| Error::parse(path, e))
}

/// The text of expmap rows, each value with `digits` significant digits (`%.{digits}g`), `\n` line ends.
pub fn format_expmap_text(values: &Array2<f64>, digits: usize) -> String {
    let mut out = String::with_capacity(values.len() * (digits + 4));
    for row in values.rows() {
        for (k, &v) in row.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            out.push_str(&format_g(v, digits));
        }
        out.push('\n');
    }
    out
}

/// `%.{digits}g` as C and Python print it (no trailing zeros; exponent form outside 1e-4..1e{digits}).
pub fn format_g(v: f64, digits: usize) -> String {
    if v == 0.0 {
        return "0".to_string();
    }
    let digits = digits.max(1);
    let sci = format!("{:.*e}", digits - 1, v);
    let (mantissa, exp) = sci.split_once('e').expect("exponent form");
    let exp: i32 = exp.parse().expect("exponent");
    let p = i32::try_from(digits).unwrap_or(i32::MAX);
    if exp < -4 || exp >= p {
        let m = trim_zeros(mantissa);
        format!("{m}e{}{:02}", if exp < 0 { '-' } else { '+' }, exp.abs())
    } else {
        let decimals = usize::try_from(p - 1 - exp).unwrap_or(0);
        trim_zeros(&format!("{v:.decimals$}")).to_string()
    }
}

fn trim_zeros(s: &str) -> &str {
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_g_matches_c() {
        // Reference: Python's '%.6g' % v.
        let cases = [
            (0.366519143, "0.366519"),
            (-8.71262664e-07, "-8.71263e-07"),
            (10.4194, "10.4194"),
            (-30.1003, "-30.1003"),
            (123456789.0, "1.23457e+08"),
            (0.0001, "0.0001"),
            (0.00001234, "1.234e-05"),
            (-0.0, "0"),
            (1.0, "1"),
            (999999.5, "1e+06"),
        ];
        for (v, want) in cases {
            assert_eq!(format_g(v, 6), want, "{v}");
        }
    }

    #[test]
    fn rows_parse_and_errors_point_at_values() {
        let a = parse_expmap_text("1,2,3,0.1,0.2,0.3\r\n4,5,6,0.4,0.5,0.6\n\n").unwrap();
        assert_eq!(a.dim(), (2, 6));
        let e = parse_expmap_text("1,2,3,0.1,0.2,0.3\n4,5,x,0.4,0.5,0.6\n").unwrap_err();
        assert_eq!((e.at.line, e.at.col), (2, 5));
        assert!(e.message.contains("value 3 of row 2"), "{e}");
        let e = parse_expmap_text("1,2,3,0.1,0.2,0.3\n4,5,6,0.4,0.5\n").unwrap_err();
        assert!(e.message.contains("row 2 has 5 values, row 1 has 6"), "{e}");
        let e = parse_expmap_text("1,2,3,4\n").unwrap_err();
        assert!(e.message.contains("3 per joint"), "{e}");
        let e = parse_expmap_text("1,2,3,0.1,,0.3\n").unwrap_err();
        assert!(e.message.contains("an empty field"), "{e}");
    }
}
