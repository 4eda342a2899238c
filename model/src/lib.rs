//! # model — the physics of the paper, and nothing else
//!
//! This crate holds the nonlinear 6-DOF model of the maglev vibration isolation
//! platform of `../shared/paper/maglev-6dof-paper.md` (equations 1–30):
//! parameters (Table 1 and section 4, converted to SI), the kinematics C, D and
//! the actuator matrices C_a, the rigid-body dynamics with the centre-of-mass
//! offset, the Lorentz force and moment map at the current attitude, the
//! umbilical-cable forces and moments, and the passive plant linearised about
//! rest. It is used by the plant (truth), the controllers (model-based sliding
//! mode control) and the allocator (actuator matrix).
//!
//! What it must never do: I/O, allocation on the hot paths, wall-clock reads or
//! randomness. Every function here is a pure function of its arguments, so that
//! every node built on it stays deterministic bit for bit.
//!
//! Units are SI throughout (m, rad, kg, N, N·m, A, s). `docs/model.md` maps each
//! paper equation to the function that implements it.

pub mod actuators;
pub mod cables;
pub mod dynamics;
pub mod kinematics;
pub mod linear;
pub mod params;
pub mod sensors;

pub use params::{Params, ParamsFile};

/// The six degrees of freedom in the order used by every 6-vector of the project:
/// x, y, z (m), rx, ry, rz (rad).
pub const DOF_NAMES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// Number of Lorentz actuators (coils).
pub const N_COILS: usize = 8;

/// 6×6 matrix.
pub type Mat6 = nalgebra::SMatrix<f64, 6, 6>;
/// 6×8 matrix (wrench per unit coil force).
pub type Mat6x8 = nalgebra::SMatrix<f64, 6, 8>;
/// 6-vector.
pub type Vec6 = nalgebra::SVector<f64, 6>;
/// 8-vector.
pub type Vec8 = nalgebra::SVector<f64, 8>;
