//! Plans with a task model saved by Python (`lfd.TaskModel.save`) from Rust.
//!
//! ```text
//! cargo run --release -p lfd-core --example reproduce -- MODEL.json [--goal X,Y] [--obstacle CLASS:X,Y ...]
//! ```
//! Prints the planned path as CSV, every value in Rust's shortest round-trip form, so that it
//! can be compared bit for bit with Python's `TaskModel.reproduce`.

use lfd_core::io;
use lfd_core::reward::Obstacle;
use std::process::ExitCode;

fn numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|v| v.trim().parse::<f64>().map_err(|e| format!("{s:?}: {e}")))
        .collect()
}

fn run() -> Result<String, String> {
    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: reproduce MODEL.json [--goal X,Y] [--obstacle CLASS:X,Y ...]")?;
    let mut goal = None;
    let mut obstacles = Vec::new();
    while let Some(a) = args.next() {
        let v = args.next().ok_or(format!("{a} needs a value"))?;
        match a.as_str() {
            "--goal" => goal = Some(numbers(&v)?),
            "--obstacle" => {
                let (class, pos) = v
                    .split_once(':')
                    .ok_or(format!("--obstacle {v:?}: expected CLASS:X,Y"))?;
                obstacles.push(Obstacle::new(numbers(pos)?, class));
            }
            other => return Err(format!("unknown option {other}")),
        }
    }
    let model = io::load(std::path::Path::new(&path), None).map_err(|e| e.to_string())?;
    let plan = model
        .reproduce(None, goal.as_deref(), &obstacles, &lfd_core::error::never)
        .map_err(|e| e.to_string())?;
    let mut out = String::new();
    for r in plan.path.row_iter() {
        let row: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    Ok(out)
}

fn main() -> ExitCode {
    match run() {
        Ok(s) => {
            print!("{s}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("reproduce: {e}");
            ExitCode::FAILURE
        }
    }
}
