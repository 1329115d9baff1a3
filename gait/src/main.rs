//! `biped-gait`: designs the gait library and validates it on the compliant plant.

use biped_gait::chain::Chain;
use biped_gait::optimize;
use biped_model::Params;

fn main() {
    let chain = Chain::<f64>::new(&Params::RABBIT);
    let args: Vec<String> = std::env::args().collect();
    let speed: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.8);
    let p0 = optimize::initial_guess(&chain, speed);
    let e0 = biped_gait::hzd::evaluate(&chain, &p0);
    println!(
        "initial: {:?}",
        e0.as_ref().map(|e| (
            e.speed,
            e.eigenvalue,
            e.zeta_end,
            e.zeta_minus,
            e.peak_torque(),
            e.mid_swing_clearance()
        ))
    );
    match optimize::design(&chain, speed, &p0) {
        Ok(d) => {
            println!(
                "ok {:?}",
                (
                    d.step.speed,
                    d.step.eigenvalue,
                    d.step.cost_of_transport,
                    d.step.peak_torque()
                )
            );
            let pre = biped_gait::hzd::pose(&chain, &d.step.vc, d.step.vc.theta_minus);
            let qd: [f64; 7] = pre.sigma.map(|v| v * (2.0 * d.step.zeta_minus).sqrt());
            let ke = chain.kinetic_energy(&pre.q, &qd);
            let loss = ke * (1.0 - d.step.impact.energy_ratio);
            let rate_plus = d.step.impact.delta * (2.0 * d.step.zeta_minus).sqrt();
            let rep = biped_gait::plant::walk(
                &Params::RABBIT,
                &d.step.vc,
                rate_plus,
                d.step.step_time,
                20,
                0,
            );
            println!("{rep:?}");
            println!("KE- {ke:.2} J, loss {loss:.2} J, loss CoT {:.3}, SL {:.3} T {:.3} delta {:.3} p {:?}", loss / (32.0 * 9.81 * d.step.step_length), d.step.step_length, d.step.step_time, d.step.impact.delta, d.params);
        }
        Err(e) => {
            println!("fail {e}");
            let mut p = p0;
            for w in [3.0, 30.0, 300.0, 3000.0] {
                let f = |x: &[f64; 17]| optimize::residuals(&chain, speed, w, x);
                p = optimize::levenberg_marquardt(&f, &p, 80).unwrap().0;
            }
            dbg_res(&chain, speed, &p);
            let e = biped_gait::hzd::evaluate(&chain, &p).unwrap();
            println!(
                "cot {} lambda {} torque {}",
                e.cost_of_transport,
                e.eigenvalue,
                e.peak_torque()
            );
            println!("{p:?}");
        }
    }
}
#[allow(dead_code)]
fn dbg_res(chain: &Chain<f64>, speed: f64, p: &[f64; 17]) {
    let r = optimize::residuals(chain, speed, 1.0, p).unwrap();
    let mut idx: Vec<usize> = (0..r.len()).collect();
    idx.sort_by(|a, b| r[*b].abs().partial_cmp(&r[*a].abs()).unwrap());
    for i in idx.iter().take(8) {
        println!("  r[{i}] = {}", r[*i]);
    }
}
