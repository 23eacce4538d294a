//! `task`: see the module docs once implemented.
