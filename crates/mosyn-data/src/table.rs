//! CSV tables with a header row.

use std::path::Path;

use ndarray::ArrayView2;

use crate::atomic::write_atomic;
use crate::error::{Error, Result};

/// Writes `values` (rows x columns) as CSV with `header` (one name per column), atomically. Values are printed
/// in the shortest form that reads back exactly.
pub fn write_csv(path: &Path, header: &[String], values: ArrayView2<'_, f64>) -> Result<()> {
    if header.len() != values.ncols() {
        return Err(Error::usage(format!("{} column names for {} columns", header.len(), values.ncols())));
    }
    write_atomic(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        let mut line = String::new();
        for row in values.rows() {
            line.clear();
            for (k, v) in row.iter().enumerate() {
                if k > 0 {
                    line.push(',');
                }
                line.push_str(&v.to_string());
            }
            line.push('\n');
            w.write_all(line.as_bytes())?;
        }
        Ok(())
    })
}
