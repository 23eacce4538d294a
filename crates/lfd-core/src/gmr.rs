//! `gmr`: see the module docs once implemented.
