//! The BVH text parser: HIERARCHY by tokens (an explicit stack, so deep nesting cannot overflow), MOTION by lines.

use ndarray::Array2;

use super::{Bvh, Motion};
use crate::error::ParseError;
use crate::skeleton::{Channel, Joint, Skeleton};
use crate::text::parse_finite;

/// A whitespace-separated token with its 1-based line and column.
#[derive(Debug, Clone, Copy)]
struct Token<'a> {
    text: &'a str,
    line: usize,
    col: usize,
}

/// Splits one line into tokens with their columns.
fn tokens_of_line<'a>(line: &'a str, line_no: usize, out: &mut Vec<Token<'a>>) {
    let bytes = line.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        while i < bytes.len() && bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        let start = i;
        while i < bytes.len() && !bytes[i].is_ascii_whitespace() {
            i += 1;
        }
        if i > start {
            out.push(Token { text: &line[start..i], line: line_no, col: start + 1 });
        }
    }
}

/// Lines of `text` with `\n`, `\r\n` (or a lone `\r`) endings removed, numbered from 1.
fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l)).enumerate().map(|(i, l)| (i + 1, l))
}

struct Cursor<'a> {
    tokens: Vec<Token<'a>>,
    pos: usize,
    /// Where the hierarchy text ended (for "unexpected end" errors).
    end_line: usize,
}

impl<'a> Cursor<'a> {
    fn next(&mut self, what: &str) -> Result<Token<'a>, ParseError> {
        let t = self.tokens.get(self.pos).copied().ok_or_else(|| {
            ParseError::new(self.end_line, 0, format!("the hierarchy ends where {what} was expected"))
        })?;
        self.pos += 1;
        Ok(t)
    }

    fn expect(&mut self, word: &str) -> Result<Token<'a>, ParseError> {
        let t = self.next(&format!("'{word}'"))?;
        if t.text == word {
            Ok(t)
        } else {
            Err(ParseError::new(t.line, t.col, format!("expected '{word}', found '{}'", t.text)))
        }
    }

    fn number(&mut self, what: &str) -> Result<f64, ParseError> {
        let t = self.next(what)?;
        parse_finite(t.text)
            .map_err(|why| ParseError::new(t.line, t.col, format!("{what}: '{}' {why}", t.text)))
    }

    /// The rest of the current token's line, joined by single spaces (a joint name may contain spaces).
    fn rest_of_line(&mut self, line: usize) -> Option<String> {
        let start = self.pos;
        while self.tokens.get(self.pos).is_some_and(|t| t.line == line && t.text != "{") {
            self.pos += 1;
        }
        (self.pos > start)
            .then(|| self.tokens[start..self.pos].iter().map(|t| t.text).collect::<Vec<_>>().join(" "))
    }
}

/// What is open on the hierarchy stack.
enum Open {
    Joint { index: usize, has_offset: bool, has_channels: bool },
    EndSite { joint: usize, has_offset: bool },
}

/// Parses BVH text. Accepts CRLF, tabs, trailing spaces, any channel order, several roots.
pub fn parse_bvh(text: &str) -> Result<Bvh, ParseError> {
    let mut lines = numbered_lines(text);
    // Tokens of the hierarchy: every line up to the one starting with MOTION.
    let mut tokens = Vec::new();
    let mut motion_line = None;
    let mut last_line = 1;
    for (no, line) in lines.by_ref() {
        last_line = no;
        if line.trim_start().starts_with("MOTION") {
            if line.trim() != "MOTION" {
                return Err(ParseError::new(
                    no,
                    0,
                    format!("expected 'MOTION' alone on its line, found '{}'", line.trim()),
                ));
            }
            motion_line = Some(no);
            break;
        }
        tokens_of_line(line, no, &mut tokens);
    }
    let mut cur = Cursor { tokens, pos: 0, end_line: last_line };
    let skeleton = parse_hierarchy(&mut cur)?;
    let motion_line = motion_line.ok_or_else(|| ParseError::new(last_line, 0, "no MOTION section"))?;
    let motion = parse_motion(&mut lines, motion_line, skeleton.channel_count())?;
    Ok(Bvh { skeleton, motion })
}

fn parse_hierarchy(cur: &mut Cursor<'_>) -> Result<Skeleton, ParseError> {
    cur.expect("HIERARCHY")?;
    let mut joints: Vec<Joint> = Vec::new();
    let mut stack: Vec<Open> = Vec::new();
    loop {
        let Some(&t) = cur.tokens.get(cur.pos) else {
            if let Some(open) = stack.last() {
                let name = match open {
                    Open::Joint { index, .. } => joints[*index].name.clone(),
                    Open::EndSite { joint, .. } => format!("the End Site of {}", joints[*joint].name),
                };
                return Err(ParseError::new(
                    cur.end_line,
                    0,
                    format!("the hierarchy ends inside {name} (missing '}}')"),
                ));
            }
            break;
        };
        cur.pos += 1;
        match (t.text, stack.last_mut()) {
            ("ROOT", None) | ("JOINT", Some(Open::Joint { .. })) => {
                let parent = match stack.last() {
                    Some(Open::Joint { index, .. }) => Some(*index),
                    _ => None,
                };
                let name = cur
                    .rest_of_line(t.line)
                    .ok_or_else(|| ParseError::new(t.line, t.col, format!("{} without a name", t.text)))?;
                cur.expect("{")?;
                joints.push(Joint { name, parent, offset: [0.0; 3], channels: Vec::new(), end_site: None });
                stack.push(Open::Joint { index: joints.len() - 1, has_offset: false, has_channels: false });
            }
            ("End", Some(Open::Joint { index, .. })) => {
                let index = *index;
                cur.expect("Site")?;
                cur.expect("{")?;
                if joints[index].end_site.is_some() {
                    return Err(ParseError::new(
                        t.line,
                        t.col,
                        format!("joint {} has a second End Site", joints[index].name),
                    ));
                }
                stack.push(Open::EndSite { joint: index, has_offset: false });
            }
            ("OFFSET", Some(open)) => {
                let mut v = [0.0; 3];
                for (k, slot) in v.iter_mut().enumerate() {
                    *slot = cur.number(&format!("OFFSET value {}", k + 1))?;
                }
                let (seen, target) = match open {
                    Open::Joint { index, has_offset, .. } => (has_offset, &mut joints[*index].offset),
                    Open::EndSite { joint, has_offset } => {
                        (has_offset, joints[*joint].end_site.get_or_insert([0.0; 3]))
                    }
                };
                if *seen {
                    return Err(ParseError::new(t.line, t.col, "a second OFFSET in the same block"));
                }
                *seen = true;
                *target = v;
            }
            ("CHANNELS", Some(Open::Joint { index, has_channels, .. })) => {
                if *has_channels {
                    return Err(ParseError::new(t.line, t.col, "a second CHANNELS in the same joint"));
                }
                *has_channels = true;
                let index = *index;
                let n_tok = cur.next("the channel count")?;
                let n: usize = n_tok.text.parse().ok().filter(|&n| n <= 6).ok_or_else(|| {
                    ParseError::new(
                        n_tok.line,
                        n_tok.col,
                        format!("channel count '{}' is not 0..6", n_tok.text),
                    )
                })?;
                let mut channels = Vec::with_capacity(n);
                for k in 0..n {
                    let c = cur.next(&format!("channel {} of {n}", k + 1))?;
                    let ch = Channel::parse(c.text).ok_or_else(|| {
                        ParseError::new(
                            c.line,
                            c.col,
                            format!(
                                "'{}' is not a channel (CHANNELS {n} declares {n}; found {k} before it)",
                                c.text
                            ),
                        )
                    })?;
                    if channels.contains(&ch) {
                        return Err(ParseError::new(c.line, c.col, format!("channel {ch} appears twice")));
                    }
                    channels.push(ch);
                }
                joints[index].channels = channels;
            }
            ("}", Some(_)) => {
                let missing_offset = match stack.pop() {
                    Some(Open::Joint { index, has_offset, .. }) => {
                        (!has_offset).then(|| joints[index].name.clone())
                    }
                    Some(Open::EndSite { joint, has_offset }) => {
                        (!has_offset).then(|| format!("the End Site of {}", joints[joint].name))
                    }
                    None => None,
                };
                if let Some(name) = missing_offset {
                    return Err(ParseError::new(t.line, t.col, format!("{name} has no OFFSET")));
                }
            }
            (word, open) => {
                let context = match open {
                    None => "expected ROOT or MOTION",
                    Some(Open::Joint { .. }) => "expected OFFSET, CHANNELS, JOINT, End Site or '}'",
                    Some(Open::EndSite { .. }) => "expected OFFSET or '}' inside End Site",
                };
                return Err(ParseError::new(t.line, t.col, format!("{context}, found '{word}'")));
            }
        }
    }
    if joints.is_empty() {
        return Err(ParseError::new(cur.end_line, 0, "the hierarchy has no ROOT"));
    }
    Ok(Skeleton { joints })
}

/// The value after `Frames:` or `Frame Time:` on its header line.
fn header_value<'a>(
    line: Option<(usize, &'a str)>,
    key: &str,
    after: usize,
) -> Result<(usize, &'a str), ParseError> {
    let (no, text) =
        line.ok_or_else(|| ParseError::new(after, 0, format!("the file ends before '{key}'")))?;
    let trimmed = text.trim();
    let rest = trimmed
        .strip_prefix(key)
        .ok_or_else(|| ParseError::new(no, 0, format!("expected '{key}', found '{trimmed}'")))?;
    Ok((no, rest.trim()))
}

fn parse_motion<'a>(
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
    motion_line: usize,
    channels: usize,
) -> Result<Motion, ParseError> {
    let mut non_empty = lines.by_ref().filter(|(_, l)| !l.trim().is_empty());
    let (no, v) = header_value(non_empty.next(), "Frames:", motion_line)?;
    let frames: usize =
        v.parse().map_err(|_| ParseError::new(no, 0, format!("Frames: '{v}' is not a whole number")))?;
    let (no, v) = header_value(non_empty.next(), "Frame Time:", no)?;
    let frame_time = parse_finite(v)
        .ok()
        .filter(|&t| t > 0.0)
        .ok_or_else(|| ParseError::new(no, 0, format!("Frame Time: '{v}' is not a positive number")))?;
    let mut values = Vec::with_capacity(frames.saturating_mul(channels).min(1 << 20));
    let mut rows = 0usize;
    let mut last = no;
    for (no, line) in non_empty {
        last = no;
        if rows == frames {
            return Err(ParseError::new(
                no,
                0,
                format!("more frame rows than the {frames} declared in Frames:"),
            ));
        }
        let before = values.len();
        for (k, tok) in line.split_ascii_whitespace().enumerate() {
            if k == channels {
                return Err(ParseError::new(
                    no,
                    0,
                    format!("frame {} has more than the {channels} values the hierarchy declares", rows + 1),
                ));
            }
            let v = parse_finite(tok).map_err(|why| {
                let col = tok.as_ptr() as usize - line.as_ptr() as usize + 1;
                ParseError::new(no, col, format!("value {} of frame {}: '{tok}' {why}", k + 1, rows + 1))
            })?;
            values.push(v);
        }
        let got = values.len() - before;
        if got != channels {
            return Err(ParseError::new(
                no,
                0,
                format!("frame {} has {got} values, the hierarchy declares {channels} channels", rows + 1),
            ));
        }
        rows += 1;
    }
    if rows < frames {
        return Err(ParseError::new(
            last,
            0,
            format!("the file ends after {rows} of the {frames} frames declared in Frames: (truncated?)"),
        ));
    }
    let values = Array2::from_shape_vec((frames, channels), values)
        .map_err(|e| ParseError::new(last, 0, format!("motion shape: {e}")))?;
    Ok(Motion { frame_time, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 0 0 0 \r\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\r\n\tJOINT Left Leg\r\n\t{\r\n\t\tOFFSET 1 -2 0\r\n\t\tCHANNELS 3 Yrotation Xrotation Zrotation\r\n\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -3 0\r\n\t\t}\r\n\t}\r\n}\r\nMOTION\r\nFrames: 2\r\nFrame Time: 0.04\r\n1 2 3 10 20 30 1 2 3 \r\n4 5 6 40 50 60 4 5 6\r\n";

    #[test]
    fn parses_a_tiny_file() {
        let b = parse_bvh(TINY).unwrap();
        assert_eq!(b.skeleton.len(), 2);
        assert_eq!(b.skeleton.joints[1].name, "Left Leg");
        assert_eq!(b.skeleton.joints[1].parent, Some(0));
        assert_eq!(b.skeleton.joints[1].end_site, Some([0.0, -3.0, 0.0]));
        assert_eq!(b.skeleton.joints[1].rotation_order().unwrap().to_string(), "YXZ");
        assert_eq!(b.skeleton.joints[0].rotation_order().unwrap().to_string(), "ZXY");
        assert_eq!(b.motion.values.dim(), (2, 9));
        assert_eq!(b.motion.values[[1, 3]], 40.0);
        assert!((b.motion.fps() - 25.0).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_line() {
        let e = parse_bvh(&TINY.replace("50 60 4", "50 x 4")).unwrap_err();
        assert_eq!(e.at.line, 20);
        assert!(e.message.contains("value 6 of frame 2"), "{e}");
        let e = parse_bvh(&TINY.replace("Frames: 2", "Frames: 3")).unwrap_err();
        assert!(e.message.contains("truncated"), "{e}");
        let e = parse_bvh(&TINY.replace("CHANNELS 3", "CHANNELS 4")).unwrap_err();
        assert!(e.message.contains("is not a channel"), "{e}");
        let e = parse_bvh(&TINY.replace("Frame Time: 0.04", "")).unwrap_err();
        assert!(e.message.contains("Frame Time:"), "{e}");
    }

    #[test]
    fn deep_nesting_does_not_overflow() {
        let mut s = String::from("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n");
        for i in 0..200_000 {
            s.push_str(&format!("JOINT j{i}\n{{\nOFFSET 0 0 0\n"));
        }
        let e = parse_bvh(&s).unwrap_err();
        assert!(e.message.contains("missing '}'"), "{e}");
    }
}
