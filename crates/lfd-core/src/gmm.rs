//! `gmm`: see the module docs once implemented.
