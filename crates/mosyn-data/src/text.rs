//! Reading text files (plain or gzip'd) and rejecting binary content with the line it starts on.

use std::io::Read;
use std::path::Path;

use crate::error::{Error, ParseError, Result};

/// Bytes that open every gzip stream.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Reads `path` whole; a gzip stream (by its magic bytes, whatever the extension) is decompressed.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    let raw = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if raw.starts_with(&GZIP_MAGIC) {
        let mut out = Vec::with_capacity(raw.len() * 4);
        flate2::read::MultiGzDecoder::new(raw.as_slice()).read_to_end(&mut out).map_err(|e| {
            Error::invalid(
                path,
                format!("gzip stream is damaged after {} decompressed bytes: {e}", out.len()),
            )
        })?;
        Ok(out)
    } else {
        Ok(raw)
    }
}

/// Reads `path` as UTF-8 text (gunzipping first if needed).
///
/// An empty file, a NUL byte or invalid UTF-8 is an error naming the line where it occurs.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read_bytes(path)?;
    text_from_bytes(bytes).map_err(|e| Error::parse(path, e))
}

/// Checks that `bytes` are non-empty, NUL-free UTF-8 and returns them as a `String`.
pub fn text_from_bytes(bytes: Vec<u8>) -> Result<String, ParseError> {
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Err(ParseError::new(1, 0, "the file is empty"));
    }
    if let Some(pos) = bytes.iter().position(|&b| b == 0) {
        let (line, col) = line_col(&bytes, pos);
        return Err(ParseError::new(line, col, "binary data (a NUL byte): not a text file"));
    }
    String::from_utf8(bytes).map_err(|e| {
        let pos = e.utf8_error().valid_up_to();
        let (line, col) = line_col(e.as_bytes(), pos);
        ParseError::new(line, col, "binary data (invalid UTF-8): not a text file")
    })
}

/// 1-based line and column of byte `pos`.
fn line_col(bytes: &[u8], pos: usize) -> (usize, usize) {
    let before = &bytes[..pos];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
    (line, pos - line_start + 1)
}

/// Parses one numeric token as `f64`, rejecting NaN and infinities.
pub(crate) fn parse_finite(token: &str) -> Result<f64, &'static str> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err("is not a finite number"),
        Err(_) => Err("is not a number"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_empty_and_binary() {
        assert_eq!(text_from_bytes(b"  \n\t".to_vec()).unwrap_err().message, "the file is empty");
        let e = text_from_bytes(b"ab\ncd\0e".to_vec()).unwrap_err();
        assert_eq!((e.at.line, e.at.col), (2, 3));
        let e = text_from_bytes(vec![b'a', b'\n', 0xff, 0xfe]).unwrap_err();
        assert_eq!((e.at.line, e.at.col), (2, 1));
    }

    #[test]
    fn finite_numbers_only() {
        assert_eq!(parse_finite("-1.5e2"), Ok(-150.0));
        assert!(parse_finite("nan").is_err());
        assert!(parse_finite("inf").is_err());
        assert!(parse_finite("1.2.3").is_err());
    }
}
