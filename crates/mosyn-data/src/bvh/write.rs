//! The BVH text writer.

use std::fmt::Write as _;

use super::Bvh;
use crate::skeleton::Skeleton;

/// How motion values are printed (offsets are always written exactly, in the shortest form).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// The shortest text that reads back to the same `f64` (lossless).
    #[default]
    Shortest,
    /// A fixed number of decimals (`%.Nf`), as most exporters write.
    Decimals(usize),
}

fn num(out: &mut String, v: f64, p: Precision) {
    // -0 prints as 0: the same value, and some readers reject "-0".
    let v = if v == 0.0 { 0.0 } else { v };
    match p {
        Precision::Shortest => write!(out, "{v}"),
        Precision::Decimals(n) => write!(out, "{v:.n$}"),
    }
    .expect("writing to a String cannot fail");
}

fn indent(out: &mut String, depth: usize) {
    out.extend(std::iter::repeat_n('\t', depth));
}

fn offset_line(out: &mut String, depth: usize, v: &[f64; 3]) {
    indent(out, depth);
    out.push_str("OFFSET");
    for &x in v {
        out.push(' ');
        num(out, x, Precision::Shortest);
    }
    out.push('\n');
}

fn open_joint(out: &mut String, s: &Skeleton, j: usize, depth: usize) {
    let joint = &s.joints[j];
    indent(out, depth);
    out.push_str(if joint.parent.is_none() { "ROOT " } else { "JOINT " });
    out.push_str(&joint.name);
    out.push('\n');
    indent(out, depth);
    out.push_str("{\n");
    offset_line(out, depth + 1, &joint.offset);
    indent(out, depth + 1);
    write!(out, "CHANNELS {}", joint.channels.len()).expect("String");
    for c in &joint.channels {
        write!(out, " {c}").expect("String");
    }
    out.push('\n');
}

fn close_joint(out: &mut String, s: &Skeleton, j: usize, depth: usize) {
    if let Some(end) = &s.joints[j].end_site {
        indent(out, depth + 1);
        out.push_str("End Site\n");
        indent(out, depth + 1);
        out.push_str("{\n");
        offset_line(out, depth + 2, end);
        indent(out, depth + 1);
        out.push_str("}\n");
    }
    indent(out, depth);
    out.push_str("}\n");
}

/// Writes the hierarchy depth-first (an explicit stack: no recursion limit) and returns the joint order used.
fn write_hierarchy(out: &mut String, s: &Skeleton) -> Vec<usize> {
    let n = s.len();
    let mut children = vec![Vec::new(); n];
    for (j, joint) in s.joints.iter().enumerate() {
        if let Some(parent) = joint.parent {
            children[parent].push(j);
        }
    }
    let mut order = Vec::with_capacity(n);
    // (joint, index of the next child to visit)
    let mut stack: Vec<(usize, usize)> = Vec::new();
    for root in (0..n).filter(|&j| s.joints[j].parent.is_none()) {
        open_joint(out, s, root, 0);
        order.push(root);
        stack.push((root, 0));
        while let Some(&mut (j, ref mut next)) = stack.last_mut() {
            if let Some(&c) = children[j].get(*next) {
                *next += 1;
                open_joint(out, s, c, stack.len());
                order.push(c);
                stack.push((c, 0));
            } else {
                stack.pop();
                close_joint(out, s, j, stack.len());
            }
        }
    }
    order
}

/// The BVH text of `bvh` (tabs for indentation, `\n` line ends).
///
/// Joints are written depth-first from each root, which is the order of every parsed file; a skeleton built in
/// another order is written depth-first with its motion columns permuted to match.
pub fn write_bvh(bvh: &Bvh, precision: Precision) -> String {
    let s = &bvh.skeleton;
    let m = &bvh.motion;
    let mut out = String::with_capacity(1024 + m.values.len() * 10);
    out.push_str("HIERARCHY\n");
    let order = write_hierarchy(&mut out, s);
    let starts = s.channel_starts();
    let columns: Vec<usize> =
        order.iter().flat_map(|&j| starts[j]..starts[j] + s.joints[j].channels.len()).collect();
    out.push_str("MOTION\n");
    writeln!(out, "Frames: {}", m.frames()).expect("String");
    out.push_str("Frame Time: ");
    num(&mut out, m.frame_time, Precision::Shortest);
    out.push('\n');
    for row in m.values.rows() {
        for (k, &c) in columns.iter().enumerate() {
            if k > 0 {
                out.push(' ');
            }
            num(&mut out, row[c], precision);
        }
        out.push('\n');
    }
    out
}
