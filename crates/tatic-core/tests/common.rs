//! Test robots shared with the Python tests (`tests/data/`): a 6-DoF arm with link offsets, a
//! prismatic joint, an unaligned continuous axis, a fixed tool and a locked side branch.

#![allow(dead_code)]

pub const ARM6: &str = include_str!("../../../tests/data/arm6.urdf");
