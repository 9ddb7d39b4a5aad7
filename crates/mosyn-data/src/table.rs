//! CSV tables with a header row.

use std::path::Path;

use ndarray::{Array2, ArrayView2};

use crate::atomic::write_atomic;
use crate::error::{Error, ParseError, Result};
use crate::text::read_text;

/// Reads a CSV table as [`write_csv`] writes it: a header row of column names, then rows of numbers, all of
/// the header's width. An empty cell, a cell that is not a number, a row of another width or a table without
/// rows is an error naming the file, the line and the column.
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Array2<f64>)> {
    let text = read_text(path)?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, head)) = lines.next() else {
        return Err(Error::invalid(path, "the table is empty"));
    };
    let header: Vec<String> = head.split(',').map(|c| c.trim().to_string()).collect();
    let mut values = Vec::new();
    let mut rows = 0;
    for (i, line) in lines {
        let mut width = 0;
        let mut col = 1;
        for cell in line.split(',') {
            let v: f64 = cell.trim().parse().map_err(|_| {
                Error::parse(path, ParseError::new(i + 1, col, format!("'{}' is not a number", cell.trim())))
            })?;
            values.push(v);
            width += 1;
            col += cell.len() + 1;
        }
        if width != header.len() {
            return Err(Error::parse(
                path,
                ParseError::new(i + 1, 0, format!("{width} values for {} columns", header.len())),
            ));
        }
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::invalid(path, "the table has a header and no rows"));
    }
    let values = Array2::from_shape_vec((rows, header.len()), values)
        .map_err(|e| Error::invalid(path, e.to_string()))?;
    Ok((header, values))
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_reads_back_exactly_and_bad_cells_name_their_place() {
        let dir = std::env::temp_dir().join(format!("mosyn-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.csv");
        let x = ndarray::array![[0.1, -2.5e-9, 3.0], [1.0 / 3.0, 7.0, -0.0]];
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        write_csv(&path, &names, x.view()).unwrap();
        let (h, y) = read_csv(&path).unwrap();
        assert_eq!((h, y), (names, x));
        std::fs::write(&path, "a,b\n1,2\n3,x\n").unwrap();
        let e = read_csv(&path).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("line 3, column 3") && e.contains("'x'"), "{e}");
        std::fs::write(&path, "a,b\n1,2,3\n").unwrap();
        assert!(read_csv(&path).unwrap_err().to_string().contains("3 values for 2 columns"));
        std::fs::write(&path, "a,b\n").unwrap();
        assert!(read_csv(&path).unwrap_err().to_string().contains("no rows"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
