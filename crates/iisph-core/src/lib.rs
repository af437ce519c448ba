//! # iisph-core
//!
//! The CPU side of iisph: scenes ([`scene`]), the cubic spline kernel ([`kernel`]), the
//! z-order neighbour grid ([`grid`]), the IISPH and WCSPH passes ([`passes`]) and the
//! simulation loop ([`Simulation`]), run sequentially or on rayon ([`Exec`]) with bitwise
//! equal results, plus particle output ([`io`]) and checkpoints ([`checkpoint`]). No GPU code lives here; `iisph-gpu`
//! ports the same passes and checks itself against this crate.

pub mod bodies;
pub mod checkpoint;
pub mod derived;
pub mod error;
pub mod exec;
pub mod grid;
pub mod io;
pub mod kernel;
pub mod mesh;
pub mod passes;
pub mod probes;
pub mod scene;
pub mod sim;
pub mod timestep;
pub mod validation;
pub mod world;

pub use error::{Error, SimulationFailure};
pub use exec::Exec;
pub use scene::{BoundaryPressure, Method, Scene};
pub use sim::{Simulation, StepStats};
