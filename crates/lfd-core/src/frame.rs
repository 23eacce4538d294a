//! `frame`: see the module docs once implemented.
