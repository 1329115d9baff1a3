//! `biped-gait`: designs the gait library and validates it on the compliant plant.
//!
//! - `biped-gait generate --out PATH`: designs every gait and writes the `no_std` table.
//! - `biped-gait validate [--steps N] [--seed S]`: walks every gait of the committed table
//!   on the compliant plant and prints its figures next to the design's.

use std::process::ExitCode;
use std::time::Instant;

use biped_gait::chain::Chain;
use biped_gait::hzd::{reevaluate, VirtualConstraints};
use biped_gait::library::{library, table_source};
use biped_gait::plant::walk;
use biped_gait::table::{Gait, GAITS};
use biped_model::Params;

fn usage() -> ExitCode {
    eprintln!("usage: biped-gait generate --out PATH | validate [--steps N] [--seed S]");
    ExitCode::from(2)
}

fn generate(out: &str) -> ExitCode {
    let chain = Chain::<f64>::new(&Params::RABBIT);
    let start = Instant::now();
    let gaits = match library(&chain) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("biped-gait: design failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    let secs = start.elapsed().as_secs_f64();
    println!(
        "command  design  plant  step_m  time_s  peak_Nm  friction  clear_m  knee_rad  eigen  CoT"
    );
    for g in &gaits {
        let e = &g.design.step;
        println!(
            "{:7.2}  {:6.3}  {:5.3}  {:6.3}  {:6.3}  {:7.1}  {:8.3}  {:7.3}  {:8.3}  {:5.3}  {:5.3}",
            g.commanded,
            e.speed,
            g.walk.mean_speed,
            e.step_length,
            e.step_time,
            e.peak_torque(),
            e.peak_friction_ratio(),
            e.mid_swing_clearance(),
            e.min_knee(),
            e.eigenvalue,
            e.cost_of_transport
        );
    }
    println!("designed {} gaits in {secs:.2} s", gaits.len());
    // Write beside the target, then rename: a reader never sees half a table.
    let tmp = format!("{out}.tmp");
    if let Err(e) =
        std::fs::write(&tmp, table_source(&gaits)).and_then(|_| std::fs::rename(&tmp, out))
    {
        eprintln!("biped-gait: cannot write {out}: {e}");
        return ExitCode::FAILURE;
    }
    println!("wrote {out}");
    ExitCode::SUCCESS
}

/// A table entry's constraints in f64.
pub fn constraints(g: &Gait) -> VirtualConstraints<f64> {
    VirtualConstraints {
        theta_plus: g.theta_plus as f64,
        theta_minus: g.theta_minus as f64,
        coeffs: g.coeffs.map(|r| r.map(|c| c as f64)),
    }
}

fn validate(steps: usize, seed: u32) -> ExitCode {
    let chain = Chain::<f64>::new(&Params::RABBIT);
    println!(
        "command_v  design_v  walked_v  step_m  step_s  peak_Nm  sat%  friction  fr_stance  clear_m  CoT    eig_design  eig_plant(eps 0.02 0.05)  rms_rad  result"
    );
    let mut all = true;
    for g in &GAITS {
        let vc = constraints(g);
        let eig_design =
            reevaluate(&chain, &vc, g.rate_plus as f64, 80).map_or(f64::NAN, |e| e.eigenvalue);
        let r = walk(
            &Params::RABBIT,
            &vc,
            g.rate_plus as f64,
            g.step_time as f64,
            steps,
            seed,
        );
        let ok = r.fall.is_none() && r.steps >= steps;
        all &= ok;
        println!(
            "{:9.2}  {:8.3}  {:8.3}  {:6.3}  {:6.3}  {:7.1}  {:4.1}  {:8.3}  {:9.3}  {:7.3}  {:5.3}  {:10.3}  {:24}  {:7.4}  {}",
            g.speed,
            g.design_speed,
            r.mean_speed,
            r.step_length,
            r.step_time,
            r.peak_torque,
            100.0 * r.saturated_fraction,
            r.peak_friction_ratio,
            r.peak_stance_friction_ratio,
            r.min_clearance,
            r.cost_of_transport,
            eig_design,
            r.eigenvalue
                .map_or("-".to_string(), |[a, b]| format!("{a:.4} {b:.4}")),
            r.output_rms,
            match &r.fall {
                None => format!("walked {} steps", r.steps),
                Some(f) => format!("FELL after {} steps: {f:?}", r.steps),
            }
        );
    }
    if all {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    match args.first().map(String::as_str) {
        Some("generate") => match value("--out") {
            Some(out) => generate(&out),
            None => usage(),
        },
        Some("validate") => {
            let steps = match value("--steps").map(|s| s.parse::<usize>()) {
                None => 20,
                Some(Ok(n)) if n > 0 => n,
                _ => return usage(),
            };
            let seed = match value("--seed").map(|s| s.parse::<u32>()) {
                None => 0,
                Some(Ok(n)) => n,
                _ => return usage(),
            };
            validate(steps, seed)
        }
        _ => usage(),
    }
}
