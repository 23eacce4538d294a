//! `inner_getters!`: the `#[pymethods]` block of a pyclass `PyX { inner: X }` whose attributes
//! read `self.inner`, written one line an attribute.
//!
//! ```ignore
//! inner_getters!(PyIocStart |s, py| {
//!     /// Best log-parameters.
//!     theta -> Bound<'py, PyArray1<f64>> = PyArray1::from_slice(py, &s.theta);
//!     loss -> f64 = s.loss;
//! } fn __repr__(&self) -> String { ... });
//! ```
//!
//! Each `name -> Type = expr;` becomes a `#[getter] fn name<'py>(&self, py: Python<'py>) -> Type`
//! returning `expr`, with the first name (`s`) bound to `&self.inner` and the second (`py`) to the
//! GIL token; what follows the braces goes into the same block (pyo3 takes one `#[pymethods]`
//! block per class).

macro_rules! inner_getters {
    ($ty:ty |$inner:ident, $py:ident| {
        $( $(#[$doc:meta])* $name:ident -> $ret:ty = $body:expr; )*
    } $($rest:tt)*) => {
        #[pymethods]
        impl $ty {
            $(
                $(#[$doc])*
                #[getter]
                #[allow(unused_variables)]
                fn $name<'py>(&self, $py: Python<'py>) -> $ret {
                    let $inner = &self.inner;
                    $body
                }
            )*
            $($rest)*
        }
    };
}
