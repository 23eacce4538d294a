//! A 1 kHz control loop with the online planner: a 20 cm reach over 2 s (2001 samples, one per
//! millisecond tick), a marker on a conveyor crossing the path at 6 cm/s and a second one moving
//! along it. Every tick waits for its 1 ms slot, gives the planner the markers' positions and
//! velocities now and takes the commanded position; at the end it prints the per-tick solve
//! time percentiles, the missed deadlines and the smallest distance to each marker.
//!
//! `cargo run --release -p lfd-core --example online_1khz`

use lfd_core::mpc::MpcParams;
use lfd_core::online::OnlinePlanner;
use lfd_core::reward::Reward;
use nalgebra::DMatrix;
use std::time::{Duration, Instant};

fn main() -> lfd_core::Result<()> {
    let (t_len, dt) = (2001usize, 0.001);
    let nominal = DMatrix::from_fn(t_len, 2, |t, k| {
        let s = t as f64 / (t_len - 1) as f64;
        let h = s * s * (3.0 - 2.0 * s); // smooth start and stop
        if k == 0 {
            0.2 * h
        } else {
            0.006 * (std::f64::consts::PI * h).sin()
        }
    });
    let reward = Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )?;
    // 20 ticks (20 ms) of look-ahead, the corridor's walls
    let params = MpcParams::default()
        .with_horizon(20)?
        .with_d_bounds(Some((vec![-0.02], vec![0.02])))?;
    let mut planner = OnlinePlanner::new(&nominal, &reward, &params, 2, dt)?;

    // marker 0: a conveyor crossing the path at x = 10 cm upwards, on the path at t = 1 s;
    // marker 1: moving along the path, 2.5 cm above it, at 5 cm/s
    let vel = [0.0, 0.06, 0.05, 0.0];
    let at = |time: f64| [0.1, -0.06 + 0.06 * time, 0.02 + 0.05 * time, 0.025];

    let period = Duration::from_secs_f64(dt);
    let mut solve_us = Vec::with_capacity(t_len);
    let mut missed = 0;
    let mut clearance = [f64::INFINITY; 2];
    let start = Instant::now();
    let mut tick = 0u32;
    while !planner.done() {
        let deadline = start + period * tick;
        while Instant::now() < deadline {
            std::hint::spin_loop();
        }
        let time = tick as f64 * dt;
        let obstacles = at(time);
        let t0 = Instant::now();
        let step = planner.step(&obstacles, None, Some(&vel), None)?;
        let took = t0.elapsed();
        solve_us.push(took.as_secs_f64() * 1e6);
        if Instant::now() > deadline + period {
            missed += 1;
        }
        tick += 1;
        // distance at the next tick, when the actor reaches the command
        let next = at(tick as f64 * dt);
        for j in 0..2 {
            let d = ((step.position[0] - next[2 * j]).powi(2)
                + (step.position[1] - next[2 * j + 1]).powi(2))
            .sqrt();
            clearance[j] = clearance[j].min(d);
        }
    }
    let wall = start.elapsed().as_secs_f64();
    solve_us.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |f: f64| solve_us[((solve_us.len() - 1) as f64 * f).round() as usize];
    println!(
        "{} ticks at 1 kHz in {wall:.3} s; ticks that ended after their 1 ms slot: {missed}",
        solve_us.len()
    );
    println!(
        "tick solve time: median {:.2} us, p90 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us",
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.999),
        solve_us[solve_us.len() - 1]
    );
    println!(
        "smallest distance: crossing marker {:.1} mm, marker moving along {:.1} mm",
        clearance[0] * 1e3,
        clearance[1] * 1e3
    );
    Ok(())
}
