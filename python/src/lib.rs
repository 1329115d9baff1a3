//! `biped_sim._native`: the Rust half of the `biped_sim` Python package.
//!
//! Two things, both thin wrappers of the project's crates:
//! - [`Sim`]: the simulated robot bus in-process, the same [`World`] (plant, mock servos
//!   and IMU, bus) and optionally the same [`FirmwareController`] that `biped-sim serve`
//!   runs, stepped in lockstep or free-running against the wall clock. The python-can
//!   interface (`biped_sim.can_interface`) is written in Python on top of it.
//! - [`Model`]: `biped_model::Model` on numpy batches of shape (N, 7): the loops run in
//!   Rust on the arrays' own memory with the GIL released.
#![deny(missing_docs)]

mod model;
mod sim;

use pyo3::prelude::*;

pyo3::create_exception!(
    _native,
    ModelError,
    pyo3::exceptions::PyValueError,
    "The model refused an input: the message names the argument and the row of the batch."
);

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<sim::Sim>()?;
    m.add_class::<model::Model>()?;
    m.add("ModelError", m.py().get_type::<ModelError>())?;
    m.add_function(wrap_pyfunction!(model::rabbit_params, m)?)?;
    m.add_function(wrap_pyfunction!(model::rust_forward_dynamics_seconds, m)?)?;
    Ok(())
}

pub(crate) use biped_host_sim::firmware::FirmwareController;
pub(crate) use biped_host_sim::world::World;
