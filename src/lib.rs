//! keyhole: powder-scale simulation of laser powder bed fusion.
//!
//! The method is that of Yu & Zhao, "Quantitative simulation of selective laser melting of
//! metals enabled by new high-fidelity multiphase, multiphysics computational tool",
//! CMAME 399 (2022) 115422. See `docs/` for the model map, the case-file reference and what
//! has been verified.
//!
//! Layout: `grid`, `comm` and `linalg` are the numerical core; `materials`, `laser` and
//! `thermal` the physics; `step` composes one time step in the paper's order (§2.6);
//! `simulation` and `run` drive a case; `case`, `io`, `diagnostics`, `validate` and `bench`
//! are the edges users see.

// `!(x > 0.0)` is used on purpose: it is true for NaN. Solver kernels index several row
// slices with one loop variable, and numerical kernels take many arguments.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop, clippy::too_many_arguments, clippy::type_complexity)]

pub mod bench;
pub mod case;
pub mod comm;
pub mod dem;
pub mod diagnostics;
pub mod evaporation;
pub mod flow;
pub mod grid;
pub mod initial;
pub mod io;
pub mod laser;
pub mod linalg;
pub mod materials;
pub mod restart;
pub mod run;
pub mod simulation;
pub mod state;
pub mod stats;
pub mod step;
pub mod sweep;
pub mod thermal;
pub mod validate;
pub mod vof;
