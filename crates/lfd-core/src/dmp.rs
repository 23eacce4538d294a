//! `dmp`: see the module docs once implemented.
