//! A table gait walks on the compliant plant (seeded start perturbation).

use biped_gait::hzd::VirtualConstraints;
use biped_gait::plant::walk;
use biped_gait::table::GAITS;
use biped_model::Params;

#[test]
fn gait_at_0_8_walks_20_steps_on_the_compliant_plant() {
    let g = GAITS
        .iter()
        .find(|g| (g.speed - 0.8).abs() < 1e-6)
        .expect("a 0.8 m/s gait");
    let vc = VirtualConstraints {
        theta_plus: g.theta_plus as f64,
        theta_minus: g.theta_minus as f64,
        coeffs: g.coeffs.map(|r| r.map(|c| c as f64)),
    };
    let r = walk(
        &Params::RABBIT,
        &vc,
        g.rate_plus as f64,
        g.step_time as f64,
        20,
        7,
    );
    println!("{r:?}");
    assert!(r.fall.is_none(), "{:?}", r.fall);
    assert!(r.steps >= 20);
    assert!(r.peak_torque <= 80.0);
    assert!(r.min_clearance >= 0.04, "{}", r.min_clearance);
    assert!(r.mean_speed > 0.5, "{}", r.mean_speed);
    // The ideal-controller stride map is smooth on its section: the two perturbation
    // sizes agree to two digits, and the walk is stable.
    let [a, b] = r.eigenvalue.expect("measured");
    assert!((a - b).abs() < 0.005, "{a} vs {b}");
    assert!(a.abs() < 1.0, "{a}");
}
