//! The standing pose the scripted HALs of the tests and the tick bench report: one
//! definition, from the model. Included with `#[path]` (not a test target of its own).

use biped_firmware::Config;
use biped_model::{idx, GroundContact, Model, Params, Stance};

/// Half the distance between the feet of the scripted pose (m).
pub const HALF_STANCE_M: f32 = 0.12;

/// Joint angles (rad), `Joint::ALL` order, of RABBIT standing at rest on
/// [`GroundContact::DEFAULT`]: hip `Config::DEFAULT.controller.hip_height_m` above the
/// feet, feet [`HALF_STANCE_M`] either side, torso upright.
pub fn standing_joint_angles() -> [f32; 4] {
    let stance = Stance {
        hip_height: Config::DEFAULT.controller.hip_height_m,
        half_stance: HALF_STANCE_M,
        alpha: 0.0,
    };
    let s = Model::new(Params::RABBIT)
        .and_then(|m| m.standing_state(&stance, &GroundContact::DEFAULT))
        .expect("the default stance is reachable");
    [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R].map(|i| s.q[i])
}
