//! `reward`: see the module docs once implemented.
