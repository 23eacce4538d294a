//! Criterion benchmark of whole IOC fits on synthetic corridor-like (8 demos, one class, walls)
//! and sweep-like (8 demos, two classes) cases, from the default clearance-based start.
//!
//! `cargo bench -p lfd-core --bench ioc` (prints each fit's iterations, forward solves and
//! termination once before timing).

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use lfd_core::ioc::{fit, IocParams};
use std::hint::black_box;
use std::time::Duration;

fn bench(c: &mut Criterion) {
    let corridor = common::corridor(8, 1);
    let sweep = common::sweep(8, 2);
    let cases = [
        (
            "corridor_8_demos",
            corridor,
            vec!["marker".to_string()],
            common::corridor_mpc(),
        ),
        (
            "sweep_8_demos",
            sweep,
            vec!["marker".to_string(), "cup".to_string()],
            Default::default(),
        ),
    ];
    let mut g = c.benchmark_group("ioc_fit");
    for (name, (nom, demos), classes, mpc) in cases {
        let params = IocParams::new(classes).expect("classes").with_mpc(mpc);
        let noms = vec![nom];
        let (_, rep) = fit(&demos, &noms, &params, None).expect("fit");
        eprintln!(
            "{name}: {} iterations, {} forward solves, loss {:.3e}, {}, {:.3} s",
            rep.iterations.len(),
            rep.n_forward,
            rep.loss,
            rep.termination,
            rep.wall_time
        );
        g.bench_function(name, |b| {
            b.iter(|| fit(black_box(&demos), &noms, &params, None).expect("fit"))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(6));
    targets = bench
}
criterion_main!(benches);
