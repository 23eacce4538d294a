//! Bindings of lfd-core's `task` (filled in with the concept).

use pyo3::prelude::*;

pub fn register(_m: &Bound<'_, PyModule>) -> PyResult<()> {
    Ok(())
}
