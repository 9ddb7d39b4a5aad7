//! A BVH skeleton: joints in file order with parents, offsets, channel layout and rotation order.

use std::fmt;

use crate::rotation::{Axis, EulerOrder};

/// One BVH channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// A translation along an axis (file units).
    Position(Axis),
    /// A rotation about an axis (degrees in the file).
    Rotation(Axis),
}

impl Channel {
    /// Parses `Xposition` ... `Zrotation` (case-insensitive, as some exporters write `XPOSITION`).
    pub fn parse(token: &str) -> Option<Channel> {
        let lower = token.to_ascii_lowercase();
        let (axis, kind) = lower.split_at_checked(1)?;
        let axis = match axis {
            "x" => Axis::X,
            "y" => Axis::Y,
            "z" => Axis::Z,
            _ => return None,
        };
        match kind {
            "position" => Some(Channel::Position(axis)),
            "rotation" => Some(Channel::Rotation(axis)),
            _ => None,
        }
    }

    /// The axis.
    pub fn axis(self) -> Axis {
        match self {
            Channel::Position(a) | Channel::Rotation(a) => a,
        }
    }

    /// True for rotation channels.
    pub fn is_rotation(self) -> bool {
        matches!(self, Channel::Rotation(_))
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Channel::Position(a) => write!(f, "{}position", a.letter()),
            Channel::Rotation(a) => write!(f, "{}rotation", a.letter()),
        }
    }
}

/// One joint of a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Its name (unique within a skeleton read from a file is not required by BVH, but usual).
    pub name: String,
    /// Index of the parent joint; `None` for a root.
    pub parent: Option<usize>,
    /// Rest translation from the parent (file units).
    pub offset: [f64; 3],
    /// Channels in file order.
    pub channels: Vec<Channel>,
    /// Offset of the `End Site` below this joint, if it has one.
    pub end_site: Option<[f64; 3]>,
}

impl Joint {
    /// The rotation channels' axes, in order.
    pub fn rotation_axes(&self) -> Vec<Axis> {
        self.channels.iter().filter(|c| c.is_rotation()).map(|c| c.axis()).collect()
    }

    /// The Euler order of the rotation channels, when there are exactly three.
    pub fn rotation_order(&self) -> Option<EulerOrder> {
        match self.rotation_axes()[..] {
            [a, b, c] => EulerOrder::from_axes([a, b, c]),
            _ => None,
        }
    }

    /// True when the joint has position channels: then they replace `offset` as its local translation.
    pub fn has_position(&self) -> bool {
        self.channels.iter().any(|c| !c.is_rotation())
    }
}

/// A tree (or forest) of joints; parents always come before their children.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    /// Joints in file order.
    pub joints: Vec<Joint>,
}

impl Skeleton {
    /// Number of joints (End Sites not counted).
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// True when there are no joints.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// Total number of channels, the width of a motion row.
    pub fn channel_count(&self) -> usize {
        self.joints.iter().map(|j| j.channels.len()).sum()
    }

    /// Index of each joint's first channel in a motion row.
    pub fn channel_starts(&self) -> Vec<usize> {
        let mut start = 0;
        self.joints
            .iter()
            .map(|j| {
                let s = start;
                start += j.channels.len();
                s
            })
            .collect()
    }

    /// `joint.channel` names for every column of a motion row, e.g. `Hips.Zrotation`.
    pub fn channel_names(&self) -> Vec<String> {
        self.joints.iter().flat_map(|j| j.channels.iter().map(move |c| format!("{}.{c}", j.name))).collect()
    }

    /// The index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The parents of all joints.
    pub fn parents(&self) -> Vec<Option<usize>> {
        self.joints.iter().map(|j| j.parent).collect()
    }

    /// The children of joint `j`, in order.
    pub fn children(&self, j: usize) -> Vec<usize> {
        (0..self.joints.len()).filter(|&c| self.joints[c].parent == Some(j)).collect()
    }
}
