//! Python bindings of lfd-core: the extension module `lfd._core`.
//!
//! Each file here binds one concept: it extracts arrays, releases the GIL (`py.detach`), calls
//! the core and converts back. No maths lives in this crate.

use pyo3::prelude::*;

mod convert;
mod error;
#[macro_use]
mod getters;

mod data;
mod dmp;
mod gmm;
mod ioc;
mod limits;
mod mpc;
mod online;
mod progress;
mod qdmp;
mod task;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    error::register(m)?;
    gmm::register(m)?;
    dmp::register(m)?;
    mpc::register(m)?;
    online::register(m)?;
    ioc::register(m)?;
    limits::register(m)?;
    task::register(m)?;
    qdmp::register(m)?;
    data::register(m)?;
    Ok(())
}
