//! `kmeans`: see the module docs once implemented.
