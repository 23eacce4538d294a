//! `mpc`: see the module docs once implemented.
