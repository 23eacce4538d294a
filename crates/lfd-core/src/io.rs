//! `io`: see the module docs once implemented.
