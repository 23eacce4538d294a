//! `ioc`: see the module docs once implemented.
