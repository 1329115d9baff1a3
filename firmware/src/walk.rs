//! The walking controller: hybrid-zero-dynamics virtual constraints from the gait
//! library ([`table::GAITS`], made by `biped-gait`), degree-5 Bezier polynomials in the
//! phase, tracked by joint PD about them plus the model's inverse-dynamics feed-forward
//! along the gait (no input-output linearisation through estimated velocities).
//!
//! Each tick, in stance-leg coordinates (`q_a = [beta_st, beta_sw, gamma_st, gamma_sw]`):
//! 0. Torso tilt: the Walker's own, the gyro integrated with the bias frozen at the walk's
//!    start; the estimator's tilt jolts by up to 0.3 rad around touchdowns and is biased
//!    by 0.03-0.1 rad on the crouched gaits, so the pull toward it
//!    ([`WalkConfig::tilt_crossover_rad_s`]) is off. Instead a level check 5 ms after each
//!    touchdown (both feet on the level ground: the rear foot's apparent height over their
//!    distance is the tilt's error) corrects the tilt and the frozen bias
//!    ([`WalkConfig::touchdown_tilt_gain`]): error < 1 mrad over 1000 steps.
//!    The estimate's foot and hip positions are turned by the difference.
//! 1. Phase `theta = alpha - beta_st + gamma_st / 2` (rad); `s` never decreases within a
//!    step. The phase rate (rad/s) is low-passed and kept within
//!    [`WalkConfig::min_rate_fraction`]..[`WalkConfig::max_rate_fraction`] of the gait's
//!    mean rate: never zero or backward at a start, and never so high that the
//!    feed-forward (which grows with the rate squared) pulls the stance foot off the
//!    ground.
//! 2. References: `h(s)` with the torso in the world frame (`alpha_d = theta + h_0 -
//!    h_2/2` of the gait at `s`) instead of `beta_st`, the other three joints' `h_1..h_3`.
//!    The outputs' offsets at a step's start are blended out over half a step; from a
//!    stand over the whole first step, with the torso and stance knee held and a
//!    swing-knee bend so the front foot clears.
//! 3. Foot placement (linear inverted pendulum on the stance foot): the orbital energy
//!    averaged over mid-stance sets where the swing foot lands relative to the gait's half
//!    step. Fully in the first step from a stand and while stopping, at
//!    [`WalkConfig::placement_gain`] (0.3) in a normal step: without it most walks stall
//!    within a few hundred steps (20 seeds x 1000 at 0.8 m/s: 3 reached 1000, 12 stalls).
//!    Push-off (a within-step reaction to a backward push near a touchdown, when the
//!    foot placement would act too late): the orbital energy is compared, each tick, with
//!    the last step's at the same phase (12 bins over the push-off's phases, interpolated; steady walking
//!    stays within 0.02 m^2/s^2). Early in a step, with it well below
//!    ([`WalkConfig::push_off_energy`]) and short of what the wanted mid-stance speed
//!    needs, while the rear foot is still down behind the hip, the swing knee extends
//!    instead of lifting (more the further behind the foot) and the swing hip lets the
//!    thigh turn: the load on the rear foot behind the stance foot turns the body forward
//!    over it. It ends when the energy suffices, the foot lifts, the hip has risen 2.5 cm
//!    or after 0.15 s (4.5 cm and 0.25 s while the energy is still below
//!    [`WalkConfig::push_off_stall_energy`]: the body would stop short of the stance foot);
//!    the swing leg then blends back into the gait, its hip's feedback capped for the
//!    rest of the step ([`WalkConfig::push_off_swing_hip_nm`]: pulled through at the
//!    hip's limit it pushed the hip back through the stance hip). Not while the gait
//!    slows from the last step (the command's ramp down has less energy by design).
//!    A forward push late in a step, after the placement was set: at a touchdown with the
//!    hip faster over the old stance foot than at the last undisturbed touchdown on the
//!    same gait by [`WalkConfig::forward_push_speed_mps`] (0.12 m/s), the next step walks
//!    a gait faster by the excess (at most 0.4 m/s): its longer, quicker step keeps up
//!    with the body (on the regulated gait the phase-rate limit held the swing leg back,
//!    the foot touched down early and short, and the body fell 2-4 steps later). That
//!    step's speed error stays out of the speed regulation's integral, and its energy
//!    profile is no push-off reference. On the launch's ramp (a new gait every step)
//!    the reference at the 4th and 5th touchdown is the touchdown before, whatever its
//!    gait, plus the gait's rise (a slowing gait moves no reference down;
//!    [`WalkConfig::forward_push_launch_steps`]).
//! 4. Joint rates: the encoder angles differenced over two periods (the servos' filtered
//!    velocities lag by several ms). Feed-forward: the model's inverse dynamics at the
//!    estimated positions with the outputs' nominal velocities and accelerations at the
//!    (clamped) phase rate, stance foot pinned: the 5x5 system for the base
//!    accelerations, `theta''` and the foot force, solved in closed form from its
//!    structure, then the joint rows of [`Model::inverse_dynamics`] (on the trig terms
//!    the estimator evaluated, with the Walker's tilt). Feedback: joint PD,
//!    the torso's through the stance hip less the swing hip's feedback; the swing hip's
//!    feedback is cut so the stance hip stays within its limit (the torso comes first).
//! 5. Touchdown from the estimate (never the plant): past [`WalkConfig::touchdown_phase`],
//!    once the swing foot has lifted, the swing foot within a few mm of the stance foot's
//!    height (or stopped near it) in the estimated kinematics turned by the Walker's tilt.
//!    Then the legs swap; the torque computed in that tick is the old stance's and acts
//!    one period later, the next tick's is the new stance's. The step's length (foot to
//!    foot) and time give its speed ([`StepReport`]); the gait for the next step is
//!    interpolated from the library at the command (followed by at most
//!    [`WalkConfig::command_step_mps`] or [`WalkConfig::command_ramp_ratio`] of the speed
//!    a step, whichever is more) plus the offset the regulation is known to settle at
//!    there ([`WalkConfig::speed_feed_forward`]: -0.05 m/s at 0.8, measured on the
//!    simulated nominal plant: re-identify it on another) plus an integral of the
//!    step speed error for the rest; the library
//!    goes on past the fastest command ([`MAX_COMMAND_MPS`], 1.2 m/s) to 1.4 m/s for it;
//!    beyond the library's ends the foot placement aims at the rest.
//!
//! Starting from a stand: the REAR foot stays (the centre of mass is ahead of it and falls
//! forward, which gives the first step its phase rate), the first gait is the
//! [`WalkConfig::launch_speed_mps`] one (0.5 m/s; the crouched faster gaits' long first
//! step lands too far ahead to vault over), the torso blends into the gait. The command
//! ramp then starts at that gait ([`WalkConfig::command_step_mps`] a step; down from it
//! only after [`WalkConfig::settle_steps`]): the start's difference from the command is no
//! offset of the speed regulation's integral (which took 20-30 steps to wind it out
//! through biped-sim: 0.8 m/s walked at 0.73 on the mean). The Robot launches once its
//! stand, trimmed after the walk request against a load its model does not know, has
//! settled (`Robot`'s launch trim), and the first step's touchdown is looked for only
//! late in its phase ([`WalkConfig::launch_touchdown_phase`]).
//! Stopping: the gait ramps down by [`WalkConfig::stop_decel_mps`] a step to the slowest
//! (on a grid that ends with a whole decrement from 0.41 m/s; from about 0.51 m/s and
//! below it starts at 0.61, so that such a stop walks the 0.51 and 0.41 gaits' longer
//! steps before the slowest, as stops from 0.7 m/s and faster do on their way down), where the body comes to rest before mid-stance with the rear foot still
//! up; that foot is put down where it is (the leg's inverse kinematics) and, once down
//! with the hip nearly still, the stand takes over (Robot: on the Walker's tilt, its
//! targets rising from the crouch over 1.5 s, its hip and knee damping 1.5 and 2 times
//! the stand's at first, blended back over the rise).
//!
//! # Status (measured in closed loop on `SimHal`, noise on, from a settled stand;
//! `cargo test --release -p biped-firmware --features sim --test walk_closed_loop -- --nocapture`)
//!
//! Gait library: the regenerated one (crouched gaits, knees 0.8-1.3 rad, mechanical cost
//! of transport 0.114 at 0.8 m/s, design stride eigenvalue 0.50), 0.3 to 1.4 m/s: the
//! gaits at 1.3 and 1.4 m/s are never commanded, only the speed regulation reaches them. Per-seed figures are
//! chaotic (a change of 1e-5 N m in the feed-forward reshuffles which seeds fail); the
//! statistics are what to read.
//! - 0.8 m/s, seeds 1..=5: 200 steps each, 0.80 m/s. 20 seeds x 1000 steps
//!   (`--ignored report_1000_steps_20_seeds`): 20 walk 1000 steps, 0 falls, 0 stalls, mean
//!   plant speed 0.802 m/s for every seed.
//! - Commanded 0.3..=1.2 m/s by 0.1 (seed 1, 60 steps, mean plant speed over the last 20):
//!   every error within +-0.01 m/s but 0.4 m/s (+0.026), mean |error| 0.005 m/s (with
//!   the speed feed-forward: 0.3..1.2 +0.001, +0.026, +0.003, +0.002, +0.002, +0.003,
//!   +0.001, +0.003, -0.007, -0.001; before it mean 0.006, 1.2 m/s -0.008, +0.018 with
//!   the library ending at 1.2). The
//!   0.3 m/s gait alone walks at 0.42 m/s in closed loop (and 0.41 on the true state, its
//!   steps 0.47 s instead of the design's 0.78 s): below the slowest gait the regulation
//!   leans the torso back ([`WalkConfig::torso_lean_rad_per_mps`]), 0.299 m/s.
//! - Speed changes (seed 1): 0.5 -> 0.8 m/s within 0.05 m/s after 5 steps (target 10;
//!   4 before the speed feed-forward); 1.0 -> 1.2 after 4, 0.8 -> 0.5 after 9 (12 before
//!   it; 12 and 14 with a ramp of 0.1 m/s a step).
//! - Stop request (after 20 steps): Stand within 10 steps and held 3 s at rest (|vx| <
//!   0.05 m/s) from every commanded speed 0.3..=1.2 by 0.1, seeds 1..=10 (100 of 100,
//!   `--ignored stop_report_seeds`): from 0.3-0.5 m/s in 3 steps (2.8-3.1 s after the
//!   request), 0.6 in 2 (1.9 s), 0.7 in 3 (2.6 s), 0.8 in 4 (3.3 s), 0.9 in 5 (4.0 s),
//!   1.0 in 7 (5.3 s), 1.1 in 8 (5.9 s), 1.2 in 9 (6.5 s). Before the ramp's start at
//!   0.61 from the slow gaits, 0.3-0.5 m/s reached the slowest gait in one or two steps
//!   and walked on at about 0.41 m/s (still walking 11 steps after the request). Through
//!   the 0.41 gait alone (a start at 0.51) 0.3 m/s walked on (10 of 10 seeds) and 7 of 20
//!   stops from 0.4-0.5 m/s fell; with the start at 0.61 but the stand's own damping in
//!   the rise, 3 of 15 stops from 0.3-0.5 m/s (seeds 1..=5) fell in the stand soon after
//!   the handover (a 25 Hz oscillation in the crouch that grew). The rest relies on the
//!   transient of the ramp: with the speed regulation's gain at 0.2 instead of 0.1 no stop
//!   comes to rest. A rest accepted at up to 0.3 m/s (instead of 0.08) or a handover at
//!   up to 0.5 m/s fell; a torso lean back on the slowest gait's steps fell.
//! - Plant mass errors at 0.8 m/s: +20 % and -20 % segments walk 100 steps at 0.804 and
//!   0.801 m/s, +10 kg torso at 0.804 (biped-sim: 168 steps at 0.813 m/s, error 0.028;
//!   with a payload estimated the Robot walks without the speed feed-forward: with it
//!   SimHal's +12 kg fell on seeds 1-5 after 57-156 steps, and +10 kg walked 0.802,
//!   biped-sim 0.811; before the feed-forward 0.801 / 0.801 / 0.801 here and +10 kg 0.804 in the README's
//!   table, not re-run to settle which).
//!   For the payload the Robot's stand estimates it from its feedback and adds it to the
//!   model's torso mass (above 5.5 kg; before, biped-sim's stand drifted back and fell at
//!   2.2 s), the launch trim (the stand after a walk request: integrals on the torso
//!   pitch, the model centre of mass's offset from the feet midpoint and the hip height,
//!   the launch once they have settled) launches it upright, and
//!   [`WalkConfig::load_torso_lean_rad`] leans the torso forward 0.0075 rad per estimated
//!   kg. Upright, the crouched gaits' stance knee (about 1.2 rad at mid-stance, about
//!   91 N m to hold 42 kg in single support, 69 N m at 32 kg) sat at its 80 N m clamp
//!   early in each stance: the walk fell after 1 step with the nominal model, after 35
//!   with the estimated payload. Seeds 1-5 x 200 steps: 6-12 kg walk (0.800-0.823 m/s),
//!   15 kg falls after 6-20 steps. Tried and dropped: the stance knee held straighter
//!   (0.1-0.3 rad, the swing knee blended to it for the touchdown): the body stalled in
//!   the second step.
//! - Torso pushes of +-10 N s at 0.8 m/s at 20 phases (s = 0.025..0.975 by 0.05), both
//!   signs: 40 of 40 recovered within 5 steps for seed 1 (forward in 1-4 steps, backward
//!   in 2-4); `--ignored push_report_seeds` for more seeds (below). Without the push-off 150 of 200: every
//!   backward push at s <= 0.225 or >= 0.775 stalled before mid-stance and the crouched
//!   stance knee gave way (FallHipLow). On the launch ramp (pushed 3-5 steps after the
//!   start, 0.6-0.8 m/s): 12 of 15 backward pushes survived (2 without the push-off); the
//!   ones at s = 0.15, 0.25 three steps in (0.63 m/s) and 0.95 five steps in fall. At the
//!   20 phases (seed 1, pushed 3, 4, 5 steps in) 55 of 60 backward pushes survive (52 of
//!   60 before the push-off went on at a low energy, [`WalkConfig::push_off_stall_energy`]):
//!   three steps in those at s = 0.275, 0.875-0.975 fall, four steps in s = 0.025.
//!   Over seeds 1-5 at 0.8 m/s, before the forward-push step, 200 of 200 (197 of 200 now,
//!   below; 199 before: seed 5's backward push at
//!   s = 0.925, 30 ms before a touchdown); seeds 6-10, backward: 100 of 100 with the
//!   speed feed-forward and the longer push-off (in 2-4 steps), 98 of 100 before (seed 8 at
//!   s = 0.925 falls as before; seed 7 at s = 0.025, recovered in 4 steps before, now
//!   takes longer: its second push-off, from a body almost at rest, goes on longer).
//!   With the step on a faster gait after a late forward push
//!   ([`WalkConfig::forward_push_speed_mps`]): seed 1's 40 of 40 as before; seeds 1-5 at
//!   the 20 phases 199 of 200 (seed 4's forward push at s = 0.825 in 6 steps, no fall);
//!   with the speed feed-forward and the push-off on to 0.8 of the wanted energy
//!   (`PUSH_FINE=1 -- --ignored push_report_seeds`) seed 1's 40 of 40, seeds 1-5 197 of
//!   200, no fall (forward pushes at s = 0.825 on seeds 2 and 4 and 0.875 on seed 3 in 6
//!   steps: missed by a step).
//!   No push-off and no forward-push step fires without a push (the closed-loop
//!   summaries print both counts: 0 at 0.8 m/s over seeds 1..=5 x 200 steps, at every
//!   commanded speed 0.3..=1.2 and in the speed changes; the forward-push step fired at
//!   0.3 and 0.5 m/s from a stand and after backward pushes until its reference was a
//!   touchdown that was no push's, outside the start's transient); 20 x 1000 steps: 0
//!   falls.
//! - Launched mid-stride (`Robot::launch_walking` on the orbit just after a touchdown,
//!   the Walker's first tilt from the line through the feet, [`Walker::level_at_start`]):
//!   100 steps at 0.3, 0.5, 0.8, 1.0, 1.2 m/s (0.300, 0.503, 0.802, 1.003, 1.196 m/s; on
//!   the estimator's first tilt, upright, all but 0.8 fell within 2 steps).
//! - On the plant's true state (`tests/walk_true_state.rs`, launched on the orbit): 20
//!   steps at 0.3, 0.5, 0.8, 1.0, 1.2 m/s (0.31, 0.52, 0.83, 1.00, 1.19 m/s; with the
//!   one-period torque delay 0.31, 0.52, 0.82, 1.00, 1.14).
//! - End to end through biped-sim (`cargo test --release -p biped-tests --test
//!   host_sim_walking`, 30 s from a stand, speed error from step 5): 0.3, 0.5, 0.8, 1.0,
//!   1.2 m/s walk at 0.319, 0.511, 0.793, 0.977, 1.141 m/s on the mean, errors 0.007,
//!   0.005, 0.008, 0.012, 0.036 m/s (0.804, 0.978, 1.143 and 0.017, 0.010, 0.035 before
//!   the speed feed-forward; 1.2: the 1.2 gait alone walks at 1.08 there, its
//!   steps 0.554 s instead of 0.508: the servos' 1 ms torque lag and one frame of latency
//!   (either alone off: 1.19-1.21; hip and knee reach the 80 N m clamp with or without
//!   them); the regulation walks it on the 1.3-1.4 gaits, 1.14-1.29 m/s in a slow
//!   swing, 1.20 over steps 20-50); `walk-speeds` (10 s a speed): 0.5 -> 0.8 m/s in 4
//!   steps, 0.8 -> 1.2 in 7, 1.2 -> 0.3 in 9 (10 and 10 before the speed feed-forward;
//!   target 10; the ramp is done in 7 steps,
//!   then the slowest gait walks its 0.42 m/s orbit; the offset the regulation carried
//!   from 1.2 m/s, +0.09, is set to the slowest gait's own, [`WalkConfig::slow_offset_mps`],
//!   at the first step on that orbit and held 2 steps: 0.30-0.31 m/s from the 10th step
//!   on, no undershoot. Before, integrated from +0.09, it leaned the torso back 4-5
//!   steps late and undershot to 0.27: 12 steps. The offset set on the ramp's last
//!   steps, on the short slow step before the orbit, or integrated on from it without
//!   the hold, tipped the body back; so did a faster lean or a lead on the ramp), no
//!   fall (it fell at the ramp's end before the regulation paused while the ramp moves),
//!   but the slow steps after 1.2 -> 0.3 clear the ground by only 3.2-4.5 cm at mid-swing
//!   (steps 54, 55, 57; the 5 cm bound holds for the gaits, not for that transient);
//!   10 N s pushes (`walk-push`, 5 a seed from 1.5 s into the walk, every 4 s;
//!   `host_sim_walking -- --ignored push_report_seeds`, `PUSH_SEEDS`, `PUSH_SEED_START`).
//!   A push counts as recovered at the first step within 0.05 m/s of the command once
//!   3 more steps are walked (or the next push came): on the earlier count, at the first
//!   such step, pushes were "recovered in 1 step" 0.5 s before a fall. Seeds 1-3 walk
//!   all five, each recovered within 5 steps. Over seeds 1-300: 6 seeds fall, 1464 of
//!   1488 pushes within 5 steps; seeds 301-600: 7 fall, 1451 of 1479, with the
//!   forward-push step on the launch ramp ([`WalkConfig::forward_push_launch_steps`]:
//!   at the 4th and 5th touchdown from a stand the reference is the last touchdown on
//!   any gait plus the gait's rise; it took the forward pushes' falls, all first pushes
//!   50-65 ms before the 4th touchdown, from 2 and 1 to 0: that mechanism is what it
//!   shows; the totals, 15 -> 13 falls, are within the noise). Before it 6 / 1452 of
//!   1480 and 9 / 1441 of 1473. Tried with it: through the 7th touchdown (6 steps), 8 / 1462
//!   of 1487 and 8 / 1442 of 1474 (the forward falls 0 too, but the body speeding back up
//!   after a backward push in the window read as a push; the forward-push reference kept
//!   across gait changes up to 0.12 m/s, below, failed that way); through the 7th with the ramp's reference
//!   also left as the regulated one after the window, 9 / 1443 of 1476 (seeds 1-300). (With the speed
//!   feed-forward, [`WalkConfig::speed_feed_forward`], alone: 12 / 1425 of 1465 and 10 /
//!   1430 of 1471; the push-off then on to 0.8 of the wanted mid-stance energy,
//!   [`WalkConfig::push_off_energy_fraction`], instead of 0.5). The feed-forward alone took
//!   the slow recoveries (106 and 109 pushes not within 5 steps, 90 and 90 on seeds that
//!   did not fall) to 40 and 41, with the longer push-off too to 28 and 32 (20 and 23 on
//!   seeds that did not fall): the integral no
//!   longer has to wind from 0 to -0.05 over 20-30 steps while pushes come every 7. At
//!   0.5 the push-off after a backward push 20-30 ms before a touchdown ended at s = 0.06
//!   with 0.22 m^2/s^2, which the next 50 ms took back: the body stopped at s = 0.3 and
//!   fell back (9 of the 22 falls). Left now: 7 of the 13 falls are the first push on the
//!   launch ramp (about 0.62 m/s plant, the gait 0.77), all backward, 0.16-0.2 s after
//!   the third touchdown (s = 0.3, the rear foot up: the energy goes to -0.07 m^2/s^2
//!   and the body stops at s = 0.36; the push-off phase to 0.4 changed nothing, 7 fall,
//!   1450 of 1479); the rest backward pushes 45-70 ms before a touchdown (seeds 22, 33,
//!   161, 330, 494) and one 0.17 s after. (Before the launch ramp's forward-push step, 10 of the 15 falls were first
//!   pushes on the ramp, 3 of them forward 50-65 ms before the fourth touchdown.) The
//!   window covers the ramp of a start to 0.8 m/s; a start to 1.2 m/s changes its gait
//!   up to the 7th touchdown, uncovered (the pushes are measured at 0.8 only). The slow recoveries left are
//!   mostly forward pushes late in a step (6 and 12 of them in the last quarter of a
//!   step, of 8 and 15 forward ones, on the two seed ranges, in 6-13 steps: the short
//!   step that ends with the push found, 1.0-1.4 m/s, is in the integral, and the
//!   integral then winds back over 5-10 steps at 0.73-0.75 m/s). Tried and dropped
//!   (seeds 1-300, with the feed-forward; the push-off setting of each was not recorded,
//!   but the two re-run below reproduce exactly with it at 0.8): that step out of the integral too, 24 fall,
//!   1386 of 1453; increments of the integral clamped at 0.01 m/s a step, 26 fall, 1393
//!   of 1430 (no slow backward recovery left, but a push's error in the integral is part
//!   of the recovery); a proportional term, 0.1 of the last step's error on the next
//!   step only, 12 and 1424 of 1458; no feed-forward while the command ramp moves (the
//!   launch), 10 and 1444 of 1472; the forward-push reference kept across gait changes
//!   up to 0.12 m/s (scaled by the gaits' speeds, to find forward pushes on the launch
//!   ramp), 24 and 1378 of 1451; the feed-forward at -0.04 / -0.06 m/s, 8 / 12 fall,
//!   1441 of 1475 / 1439 of 1470. Re-run with the push-off at 0.8 on both seed
//!   ranges: no feed-forward on the ramp 10 / 1444 of 1472 and 9 / 1442 of 1476 (with the
//!   push-off at 0.5, seeds 1-300: 19 / 1410 of 1460); -0.04 m/s 8 / 1441 of 1475 and 14 /
//!   1424 of 1463; the adopted setting 6 / 1452 of 1480 and 9 / 1441 of 1473: neither is
//!   better over the 600 seeds, and the differences are within the noise (about +-6 falls
//!   per 300 seeds). The feed-forward alone (push-off at 0.5), re-run: 12 / 1425 of 1465
//!   and 10 / 1430 of 1471. With the feed-forward, the push-off on to 1.0 of the energy instead of 0.8:
//!   seeds 1-300 8 fall, 1448 of 1473; seeds 301-600 10, 1431 of 1470. Before the
//!   feed-forward: 11 seeds fall (27 before
//!   the swing hip's gentle return after a push-off, [`WalkConfig::push_off_swing_hip_nm`],
//!   31 before the forward-push step), 1369 of 1475 pushes within 5 steps (1328 of 1444,
//!   1314 of 1423); seeds 301-600: 19 fall (29, 43), 1340 of 1449 (1298 of 1428, 1269 of
//!   1400). The backward pushes' falls went from 23 and 22 to 7 and 13: after the
//!   push-off the swing leg, re-offset from behind the hip, was pulled through at the
//!   hip's 80 N m limit while the phase ran at its rate limit, and the stance hip's
//!   compensation pushed the hip back (seed 11: 0.71 -> 0.25 m/s in 90 ms after the
//!   push-off, the stance foot unloaded in a hop, the swing foot landed 0.89 m ahead;
//!   seed 4: the rear foot came down behind). Left: backward pushes 0.09-0.17 s after a
//!   touchdown (2 and 6) and 13-107 ms before one (5 and 7), FallHipLow 1-2 steps later;
//!   forward pushes 45-70 ms before a touchdown (4 and 6). Tried with it: the push-off
//!   ended once the hip rises at 0.3 m/s (steady steps reach 0.27; the push-off drives it
//!   to 0.7): 137 and 148 fall; the swing hip free during the push-off (its reference rate
//!   the measured one) 43 and 41, its damping doubled 32 and 40; the return's cap at 30 N m
//!   27 and 30 (the falls after a touchdown 2 and 5, those before it 21 and 19), at 65 N m
//!   11 and 20. The figures before it: the falls by the push before them: forward pushes were 14 and 22 of
//!   the 31 and 43, every one 45-70 ms before a touchdown (the foot placement already
//!   set; the next step touched down after 0.32 s instead of 0.59, then the body fell
//!   back, FallHipLow); now 4 and 7. The rest are backward pushes, 23 and 22: 14 and 11
//!   within 60 ms before a touchdown, 9 and 11 up to 0.18 s after one (FallHipLow 1-2
//!   steps later: one such step touched down 0.26 s after the push-off's step began).
//!   The slow recoveries (7-16 steps; before the swing hip's cap 116 and 130 pushes not
//!   within 5 steps, with it 106 and 109, 90 and 90 of them on seeds that did not fall;
//!   before it 30 and 39
//!   of those on seeds that did not fall after forward pushes late in a step) are the speed regulation's: through
//!   biped-sim the 0.8 m/s gait walks at 0.845 (the integral settles near -0.045, about
//!   10 % of the error a step), so a walk 0.03-0.05 m/s fast for 10-20 steps after the
//!   launch or a push sits at the tolerance, and a pushed step's error (0.2-0.45 m/s)
//!   stays in the integral. Tried and dropped (seeds 1-300, new metric): the pushed
//!   step (mid-stance energy 0.15 m^2/s^2 off the last undisturbed step's) out of the
//!   integral, 39 fall, 1207 of 1417 (forward pushes recover slower: the plant walks
//!   fast after the launch and a forward push's error in the integral slowed it); that
//!   and its placement at gain 0.8, 41 and 1234 of 1398; the forward-push step with its
//!   placement at 0.8, 30 and 1304 of 1441; with the regulation's gain 0.2, 26 and 1271
//!   of 1441 (backward pushes slower), with the pushed step out of the integral too, 32
//!   and 1185 of 1435; the phase rate limited at 1.6 of the mean instead of 1.3, 100
//!   fall; a slower gait after a slow touchdown (the forward-push step both ways), 53
//!   fall; the forward-push step's gain 0.7 / 1.3 instead of 1: 32 / 30 fall, 1322 /
//!   1331; the push-off at an energy deficit of 0.15 instead of 0.25: 25 fall, 1327 of
//!   1448 (within the seeds' noise, not kept). Before that, integrating only the error
//!   within 0.1 m/s and letting the rest act through a term that decays by 0.7 a step:
//!   1372 of 1422 (first-step count), 30 fall, but 0.8 -> 1.2 m/s then took 14 steps
//!   instead of 10 (the lag of a ramp up is an offset the faster gaits need); without
//!   the decaying term 11 of 60 seeds fell instead of 2.
//!   20 seeds x 1000 steps at 0.8 m/s through biped-sim (in `tests/run-all.sh`): 1423
//!   steps each, 0 falls, 0.802 m/s. Cost of transport 0.115 (target 0.10), mid-swing
//!   clearance >= 5.5 cm, peak torque 80 N m (the clamp), friction ratio reaching mu =
//!   0.8 on some steps; stride-map |lambda| 0.27 at 0.8 m/s (0.21 / 0.27 / 0.36 at the
//!   three perturbation sizes, spread 56 %, poorly determined; 0.34, 0.34 / 0.33 / 0.38
//!   before the speed feed-forward). Input-output linearisation in place of the PD
//!   (measured before the speed feed-forward, not adopted: gait/README.md, "Input-output
//!   linearisation in the firmware") walks the 0.57-bound table at CoT 0.098 and
//!   |lambda| 0.53 with 5.3 cm of clearance, but falls in the profile's 1.2 -> 0.3 m/s
//!   ramp down.
//!   A stop through the bus (`MotionCommand` stand after 6 s of walking): Stand 2.3 /
//!   2.8 / 2.9 / 5.2 / 6.55 s after the command from 0.3 / 0.5 / 0.8 / 1.0 / 1.2 m/s, at
//!   rest.
//! - Cost on the M4F (`firmware/qemu/run.sh`, `firmware_walk`: 20 steps at 0.8 m/s from
//!   a stand on the MCU): whole tick min 4021 / median 4221 / max 5741 instructions
//!   (the max is a touchdown tick; 4261 / 5701 before the launch ramp's forward-push
//!   step and its mends, code layout; 6101 after the speed feed-forward and the longer
//!   push-off while the touchdown copied the Walker's config, 5661 before them; 5621 before the second reading's refactors, code layout; 5581 before the review's mends of the forward-push step, 4221 / 5541 before
//!   the push-off's swing-hip cap; flash of `firmware_size` 63,460 B (63,364 before the
//!   launch ramp's forward-push step and the last mends, 63,252 before a
//!   payload was walked without the feed-forward, 63,188 before the feed-forward's clamp, 63,032 before the feed-forward, 62,936 before the mends, 62,736 before the cap), `Robot<16>` 2992 B
//!   (2984, 2952), tick stack 1772 B (1756, 1692)),
//!   against 5000 / 8000: met (6141 / 7461 with a 5x5 Gauss-Jordan solve for the
//!   feed-forward and the trig terms evaluated again). `tick_stages`: the Walker 2240
//!   median (3720 max, the touchdown ticks; 3640 before the launch ramp's forward-push
//!   step and its mends; 4080 with the config copied at a touchdown,
//!   2200 / 3520 before the speed feed-forward; the foot placement adds about 450 in the
//!   second half of a step), the estimator 1120, sensors 440.

/// The stop ramp's grid lies this far above the slowest gait (m/s).
const STOP_GRID_OFFSET_MPS: f32 = 0.01;

/// A stop ramp that would start below this point of its grid (0.61 m/s: `k = 3` in
/// `slowest + 0.01 + k * stop_decel_mps`) less one starts at it (see
/// [`Walker::request_stop`]).
const STOP_LOW_START_K: u32 = 3;

/// Phase bins of the last step's orbital-energy profile (over the push-off's phases).
const ENERGY_BINS: usize = 12;

pub mod bezier;
pub mod table;

use biped_model::{
    idx, FootForces, JointTorques, Model, ModelError, SinCos, State, Trig, TrigTerms, Vec2, DOF,
};

use crate::config::ControllerConfig;
use crate::estimator::Estimate;
use crate::math::{clamp, clamp_abs};
pub use table::{Gait, GAITS};

/// A leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Leg {
    /// The left leg.
    Left,
    /// The right leg.
    Right,
}

impl Leg {
    /// The other leg.
    pub fn other(self) -> Leg {
        match self {
            Leg::Left => Leg::Right,
            Leg::Right => Leg::Left,
        }
    }

    /// Model indices of `[beta_st, beta_sw, gamma_st, gamma_sw]` with this leg in stance.
    const fn joints(self) -> [usize; 4] {
        match self {
            Leg::Left => [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R],
            Leg::Right => [idx::BETA_R, idx::BETA_L, idx::GAMMA_R, idx::GAMMA_L],
        }
    }
}

/// Walking controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WalkConfig {
    /// Swing hip stiffness (N m/rad) on `beta_sw - h_1(s)`.
    pub swing_hip_kp: f32,
    /// Swing hip damping (N m s/rad).
    pub swing_hip_kd: f32,
    /// Swing knee stiffness (N m/rad) on `gamma_sw - h_3(s)`.
    pub swing_knee_kp: f32,
    /// Swing knee damping (N m s/rad).
    pub swing_knee_kd: f32,
    /// Stance knee stiffness (N m/rad) on `gamma_st - h_2(s)`.
    pub stance_knee_kp: f32,
    /// Stance knee damping (N m s/rad).
    pub stance_knee_kd: f32,
    /// Torso stiffness (N m/rad) on the world-frame torso angle, through the stance hip.
    pub torso_kp: f32,
    /// Torso damping (N m s/rad).
    pub torso_kd: f32,
    /// The orbital energy is averaged over this phase range.
    pub energy_phase_lo: f32,
    /// ... up to this phase; the placement acts after it.
    pub energy_phase_hi: f32,
    /// The wanted mid-stance speed as a fraction of the command.
    pub mid_speed_ratio: f32,
    /// The placement moves the foot at most this far from the gait's half step (m).
    pub max_placement_m: f32,
    /// Crossover of the Walker's own tilt toward the estimator's (rad/s; 0: off, the
    /// estimator's tilt is biased by several hundredths on the crouched gaits).
    pub tilt_crossover_rad_s: f32,
    /// Time constant of the phase-rate filter (s).
    pub rate_time_constant_s: f32,
    /// Time constant of the hip-velocity filter for the foot placement (s).
    pub velocity_time_constant_s: f32,
    /// The phase rate used for the references is at least this fraction of the gait's
    /// mean rate `(theta- - theta+) / step_time`: never zero or backward.
    pub min_rate_fraction: f32,
    /// ... and at most this multiple of it: the feed-forward grows with the rate squared,
    /// and a gait run too fast asks the stance foot to pull on the ground (it lifts off).
    pub max_rate_fraction: f32,
    /// The foot placement's weight in a normal step (0..=1; 0: the library's own).
    pub placement_gain: f32,
    /// The gait is never interpolated below this speed (m/s). (With the old library the
    /// gaits below 0.95 m/s stalled in closed loop; with the regenerated one every gait
    /// walks, so it is the slowest gait's speed.)
    pub min_gait_speed_mps: f32,
    /// The foot placement's gain while stopping (0..=1).
    pub stop_placement_gain: f32,
    /// A stop that has not come to rest is completed at a touchdown (the last resort)
    /// once this many steps have begun on the slowest gait at the ramp's end: the bound
    /// follows the ramp's length from whatever gait the stop starts (from the library's
    /// fastest, 1.4 m/s, ten steps at 0.1 m/s a step), instead of a count from the
    /// request (12, which left 2 steps on the slowest gait from 1.4 m/s and would end a
    /// slower ramp or a longer library before the slowest gait).
    pub stop_brake_steps: u32,
    /// While stopping, the gait's speed drops by this much a step (m/s).
    pub stop_decel_mps: f32,
    /// ... and on the slowest gait the stop's placement gain grows by this a step.
    pub stop_gain_step: f32,
    /// Stopping on the slowest gait: once the hip moves at most this fast over the
    /// stance foot (m/s), the rear foot behind it, that foot is put down ...
    pub stop_rest_speed_mps: f32,
    /// ... and the swing foot at most this high over the stance foot (m).
    pub stop_rest_height_m: f32,
    /// Once that rear foot is down the stand takes over with the hip at most this fast
    /// (m/s).
    pub stop_handover_speed_mps: f32,
    /// The rear foot is put down aiming this far below the stance foot's level (m).
    pub settle_depth_m: f32,
    /// A start from a stand walks this gait's speed in its first step (m/s).
    pub launch_speed_mps: f32,
    /// The foot placement's weight in the first step from a stand (0..=1).
    pub launch_placement_gain: f32,
    /// The first step from a stand blends the torso into the gait (instead of holding
    /// its standing pose): a stand leaning back (a heavier torso than the model's) then
    /// tips forward over the rear foot.
    pub launch_torso_blend: bool,
    /// Swing-knee bend added in the first step from a stand, at its middle (rad): the
    /// foot clears the ground on a step that starts from double support.
    pub launch_clearance_rad: f32,
    /// In the first step from a stand touchdown is looked for only past this phase `s`:
    /// a body heavier than the model's sinks on its held stance knee, and the swing foot
    /// hovering a few mm up near `s = 0.9` passed for landed (the step then took a foot
    /// still in the air for the stance and lost the walk: +10 kg on the torso).
    pub launch_touchdown_phase: f32,
    /// Touchdown is looked for only past this phase `s` ...
    pub touchdown_phase: f32,
    /// ... and once the swing foot has been this high above the stance foot (m).
    pub lift_height_m: f32,
    /// Touchdown: the swing foot at most this high above the stance foot (m).
    pub touchdown_height_m: f32,
    /// Touchdown also: the swing foot within this height of the stance foot (m) ...
    pub touchdown_band_m: f32,
    /// ... and descending slower than this relative to it (m/s): it has stopped.
    pub touchdown_speed_m_s: f32,
    /// Per-step speed regulation: the gait's speed moves by this times the step's speed
    /// error (m/s per m/s).
    pub speed_gain: f32,
    /// The speed regulation's integral offset stays within this of the command (m/s);
    /// [`WalkConfig::speed_feed_forward`] comes on top of it, itself held within this
    /// too, so the two together stay within twice this (and the foot placement's aim
    /// within [`WalkConfig::max_beyond_mps`] of the library's ends).
    pub max_correction_mps: f32,
    /// A changed command is followed by at most this much a step (m/s) ...
    pub command_step_mps: f32,
    /// ... or by this fraction of the ramp's speed, if that is more.
    pub command_ramp_ratio: f32,
    /// Steps after a start before the speed regulation begins.
    pub settle_steps: u32,
    /// At a touchdown the landed foot's height over the stance foot, less
    /// [`WalkConfig::touchdown_level_m`], over the step's length is the tilt's error (both
    /// feet are on level ground); this fraction of it is taken out of the Walker's tilt.
    pub touchdown_tilt_gain: f32,
    /// The landed foot's apparent height at a touchdown with the tilt right (m): where
    /// the detection fires.
    pub touchdown_level_m: f32,
    /// The level check is made this many ticks after a touchdown.
    pub level_check_ticks: u32,
    /// The level check's error over the step's time corrects the frozen gyro bias by
    /// this fraction (rad/s per rad/s).
    pub touchdown_bias_gain: f32,
    /// The speed regulation may ask the foot placement for up to this much beyond the
    /// library's slowest and fastest gaits (m/s).
    pub max_beyond_mps: f32,
    /// ... by the foot placement, and below the slowest gait a torso lean back of this
    /// much per m/s (rad s/m).
    pub torso_lean_rad_per_mps: f32,
    /// After a ramp down to the slowest gait the speed regulation's integral offset is
    /// set to this (m/s; biped-sim's integral settles there walking 0.3 m/s on the 0.3
    /// gait, which walks 0.42 on its own; [`WalkConfig::speed_feed_forward`] at that
    /// speed comes on top of it, 0 by default) ...
    pub slow_offset_mps: f32,
    /// ... at the first step at least this much faster than that gait (m/s; not the
    /// short slow step where the body first stops catching up with the ramp) ...
    pub slow_offset_min_excess_mps: f32,
    /// ... and at most this much (m/s: the plant walks that gait's own orbit) ...
    pub slow_offset_max_excess_mps: f32,
    /// ... and held for this many steps before the integral goes on; only within this
    /// many steps of the ramp's arrival (later, a step on that orbit is a push, not the
    /// ramp's lag; biped-sim: the third step after it).
    pub slow_offset_hold_steps: u32,
    /// See [`WalkConfig::slow_offset_hold_steps`].
    pub slow_offset_window_steps: u32,
    /// Time constant of the filter on the orbital energy's deviation from the last
    /// step's at the same phase (s).
    pub energy_dev_time_constant_s: f32,
    /// A touchdown with the hip this much faster over the old stance foot than at the
    /// last undisturbed touchdown on the same gait (m/s; a forward push late in the step,
    /// after the foot placement was set) ... A touchdown is the reference when it lies
    /// within this of the reference before it on the same gait, or, after a gait change
    /// or with no reference, when its step walked within this of the speed aimed at; a
    /// gait change at a step that did not leaves no reference until one does (a backward
    /// push's slow step, and the regulation's gait change it causes, would make the
    /// body's speeding back up read as a push).
    pub forward_push_speed_mps: f32,
    /// ... walks the next step on a gait faster by this times the excess (its longer,
    /// quicker step keeps up with the body; on the regulated gait the swing foot, its
    /// references held back by the phase-rate limit, touched down short and the body
    /// fell 2-4 steps later) ...
    pub forward_push_gain: f32,
    /// ... by at most this (m/s); that step's speed error stays out of the integral. A
    /// NaN or non-positive product of the gain and the excess, or a NaN bound, is no
    /// step on a faster gait (nor is one at the fastest gait already).
    pub forward_push_max_mps: f32,
    /// Only where the last touchdown's gait lies within this of the one just ended (m/s;
    /// the speed at a touchdown grows with the gait's).
    pub forward_push_max_gait_change_mps: f32,
    /// On the launch's ramp from a stand the gait changes every step and there is no
    /// touchdown on the same gait to compare with: at the touchdown that ends step `n`
    /// from the stand (1-based) for `settle_steps + 1 < n <= forward_push_launch_steps
    /// + 1` (defaults 2 and 4: the 4th and 5th touchdowns) the reference is the hip's
    /// speed at the touchdown before, whatever its gait, plus the gait's rise since (m/s
    /// for m/s; a gait that slows moves no reference down, so that the plant's lag
    /// behind a slowing ramp cannot read as a push). Earlier the body
    /// speeds up on the launch gait; later, a backward push's slow step in the window
    /// made the body's speeding back up read as a push (through the 7th touchdown: 8 and
    /// 8 seeds fell of 300 and 300, 6 and 7 at this). At most `settle_steps`: none.
    pub forward_push_launch_steps: u32,
    /// Push-off (a backward push near a touchdown, see `Walker::tick` step 3b): only
    /// before this phase of the step ...
    pub push_off_phase: f32,
    /// ... with the orbital energy this far below the last step's at the same phase
    /// (m^2/s^2; steady walking stays within 0.02, a 0.1 m/s speed step changes it by
    /// about 0.16, a 10 N s push by 0.4-1.0) ...
    pub push_off_energy: f32,
    /// ... and below this fraction of the wanted mid-stance speed squared (the wanted
    /// speed is [`WalkConfig::mid_speed_ratio`] of the foot placement's aim, 0.75 m/s at a
    /// 0.8 command, so 0.8 here is about 0.70 of the command's; the deviation
    /// alone also follows a faster step before, after a forward push); the push-off also
    /// ends once the energy is above it. At 0.5 a backward push 20-30 ms before a
    /// touchdown ended its push-off at s = 0.06 with 0.22 m^2/s^2, which the next 50 ms
    /// took back (the steady step's energy there is about 0.6): the body stopped at
    /// s = 0.3 and fell back (biped-sim: 9 of 22 falls over seeds 1-600; with 0.8, 15
    /// falls in all instead of 22, with 1.0, 18) ...
    pub push_off_energy_fraction: f32,
    /// ... with the rear foot at most this high over the stance foot (m; it ends 2 cm
    /// higher) ...
    pub push_off_height_m: f32,
    /// ... and at least this far behind the hip (m); not in a step whose gait is slower
    /// than the last step's by more than [`WalkConfig::push_off_max_gait_change_mps`],
    /// nor after a step faster than the speed now aimed at by more than
    /// [`WalkConfig::push_off_max_overspeed_mps`].
    pub push_off_behind_m: f32,
    /// See [`WalkConfig::push_off_behind_m`] (m/s).
    pub push_off_max_gait_change_mps: f32,
    /// See [`WalkConfig::push_off_behind_m`] (m/s). The step's speed is compared with
    /// the foot placement's aim (the ramp's target plus the feed-forward plus the
    /// integral), which at a 0.8 m/s command settles at about 0.75 (as the integral alone
    /// did), while the plant walks about 0.80: steady steps sit about 0.05 above the aim
    /// and the fastest (about 0.06 above the command) about 0.11, a margin of about 0.04
    /// to this bound.
    pub push_off_max_overspeed_mps: f32,
    /// The swing knee's reference is extended from where it is by this much per m of
    /// the foot behind the hip beyond 5 cm (rad/m) ...
    pub push_off_knee_rad_per_m: f32,
    /// ... but at least this much (rad) ...
    pub push_off_min_extend_rad: f32,
    /// ... and at most this much (rad).
    pub push_off_knee_rad: f32,
    /// The push-off lasts at most this long (s) ...
    pub push_off_max_s: f32,
    /// ... extends the knee no further than this (rad) ...
    pub push_off_min_knee_rad: f32,
    /// ... and ends once the hip has risen this much over the stance foot (m): pushed
    /// on, the body leaves the ground.
    pub push_off_rise_m: f32,
    /// While the orbital energy over the stance foot is below
    /// [`WalkConfig::push_off_stall_energy`] (the body would stop short of the foot and
    /// fall back, or only just pass it), the push-off lasts up to this long (s) instead
    /// of [`WalkConfig::push_off_max_s`] ...
    pub push_off_stall_max_s: f32,
    /// ... and lets the hip rise this much (m) instead of
    /// [`WalkConfig::push_off_rise_m`] (biped-sim, seed 3: a backward push on the launch
    /// ramp at 0.63 m/s, s = 0.14, ended at 2.5 cm with the energy at -0.13 m^2/s^2 and
    /// fell back; SimHal's backward pushes at s = 0.025, 0.075 with this rise at any
    /// energy lifted the stance foot off and stalled).
    pub push_off_stall_rise_m: f32,
    /// See [`WalkConfig::push_off_stall_max_s`] (m^2/s^2; 0 gave seed 3 above recoveries
    /// in 16 and 12 steps instead of 5 and 1).
    pub push_off_stall_energy: f32,
    /// After a push-off, for the rest of its step, the swing hip's feedback is at most
    /// this (N m): at the hip's limit (80 N m) the swing leg, re-offset from behind and
    /// pulled after a phase that runs at its rate limit, swung through in 0.2 s, and
    /// the stance hip's compensation pushed the hip back (biped-sim seed 11: 0.71 ->
    /// 0.25 m/s in 90 ms, the foot landed 0.89 m ahead, FallHipLow). Seeds 1-300 /
    /// 301-600 falls: 80 (none) 27 / 29, 65: 11 / 20, 50: 11 / 19, 30: 27 / 30. NaN or
    /// negative: no cap.
    pub push_off_swing_hip_nm: f32,
    /// The speed regulation's feed-forward: knots `[command (m/s), offset (m/s)]` in
    /// ascending command, linearly interpolated (the end knots' offsets beyond them),
    /// added to the integral's offset on the foot placement's reference (and the gait's
    /// speed). It is the offset the integral settles at in closed loop: at 0.8 m/s the
    /// library's gait walks about 0.05 m/s fast (biped-sim 0.845, SimHal 0.85), and the
    /// integral, at [`WalkConfig::speed_gain`] of the error a step, took 20-30 steps to
    /// wind to -0.05 after the launch, the steps sat at the 0.05 m/s tolerance meanwhile,
    /// and a push's step speed error in it moved them out of it for 7-16 steps (seeds
    /// 1-300 with 10 N s pushes: 106 of 1475 pushes not recovered within 5 steps; 40 of
    /// 1465 with it, 28 of 1480 with the longer push-off,
    /// [`WalkConfig::push_off_energy_fraction`] 0.8, too). Settled offsets measured
    /// through biped-sim: -0.035 at 0.3 m/s (see
    /// [`WalkConfig::slow_offset_mps`]), -0.025 at 0.5, -0.05 at 0.8, +0.024 at 1.0,
    /// +0.078 at 1.2 (the servos' lag; SimHal's there is near 0): the default covers
    /// 0.7-0.9 m/s, where both simulations agree, tapering to 0 at 0.5 and 1.0. These are
    /// the simulated nominal plant's (the Robot walks a payload its stand has estimated
    /// without them): on hardware, or with a payload, re-identify them
    /// (all knots' offsets 0, walk 30 steps at each knot's speed, read
    /// [`Walker::velocity_offset_mps`], add it to that knot's offset); all offsets 0 is no
    /// feed-forward. The knots are keyed on the command ramp's current target, not the
    /// command. A knot pair with a non-positive or NaN span is skipped; a NaN or infinite
    /// result is no feed-forward (0). The result is held within
    /// [`WalkConfig::max_correction_mps`] and within what the foot placement can aim at
    /// (the library's ends and [`WalkConfig::max_beyond_mps`]): beyond it the integral
    /// would have to cancel it. Stopping, none.
    pub speed_feed_forward: [[f32; 2]; 4],
    /// The torso reference leaned forward by this (rad) over the gait's: 0 by default;
    /// the Robot sets it for a payload its stand has estimated.
    pub load_torso_lean_rad: f32,
}

impl WalkConfig {
    /// Defaults (tuned in closed loop on the simulation HAL, `tests/walk_closed_loop.rs`).
    pub const DEFAULT: WalkConfig = WalkConfig {
        swing_hip_kp: 800.0,
        swing_hip_kd: 15.0,
        swing_knee_kp: 300.0,
        swing_knee_kd: 2.0,
        stance_knee_kp: 400.0,
        stance_knee_kd: 8.0,
        torso_kp: 200.0,
        torso_kd: 15.0,
        energy_phase_lo: 0.2,
        energy_phase_hi: 0.5,
        mid_speed_ratio: 0.9,
        max_placement_m: 0.15,
        tilt_crossover_rad_s: 0.0,
        rate_time_constant_s: 0.02,
        velocity_time_constant_s: 0.05,
        min_rate_fraction: 0.3,
        max_rate_fraction: 1.3,
        placement_gain: 0.3,
        stop_placement_gain: 0.3,
        stop_brake_steps: 4,
        stop_decel_mps: 0.1,
        stop_gain_step: 0.2,
        stop_rest_speed_mps: 0.08,
        stop_rest_height_m: 0.01,
        stop_handover_speed_mps: 0.2,
        settle_depth_m: 0.01,
        launch_speed_mps: 0.5,
        min_gait_speed_mps: 0.3,
        launch_placement_gain: 1.0,
        launch_torso_blend: true,
        launch_clearance_rad: 0.4,
        launch_touchdown_phase: 0.95,
        touchdown_phase: 0.6,
        lift_height_m: 0.02,
        touchdown_height_m: 0.004,
        touchdown_band_m: 0.01,
        touchdown_speed_m_s: 0.05,
        speed_gain: 0.1,
        max_correction_mps: 0.3,
        command_step_mps: 0.1,
        command_ramp_ratio: 0.2,
        settle_steps: 2,
        touchdown_tilt_gain: 0.5,
        touchdown_level_m: 0.0016,
        level_check_ticks: 5,
        touchdown_bias_gain: 0.1,
        max_beyond_mps: 0.1,
        torso_lean_rad_per_mps: 1.0,
        slow_offset_mps: -0.035,
        slow_offset_min_excess_mps: 0.07,
        slow_offset_max_excess_mps: 0.15,
        slow_offset_hold_steps: 2,
        slow_offset_window_steps: 5,
        energy_dev_time_constant_s: 0.01,
        forward_push_speed_mps: 0.12,
        forward_push_gain: 1.0,
        forward_push_max_mps: 0.4,
        forward_push_max_gait_change_mps: 0.02,
        forward_push_launch_steps: 4,
        push_off_phase: 0.3,
        push_off_energy: 0.25,
        push_off_energy_fraction: 0.8,
        push_off_height_m: 0.05,
        push_off_behind_m: 0.0,
        push_off_max_gait_change_mps: 0.05,
        push_off_max_overspeed_mps: 0.15,
        push_off_knee_rad_per_m: 1.2,
        push_off_min_extend_rad: 0.1,
        push_off_knee_rad: 0.4,
        push_off_max_s: 0.15,
        push_off_stall_max_s: 0.25,
        push_off_min_knee_rad: 0.3,
        push_off_rise_m: 0.025,
        push_off_stall_rise_m: 0.045,
        push_off_stall_energy: 0.05,
        push_off_swing_hip_nm: 50.0,
        speed_feed_forward: [[0.5, 0.0], [0.7, -0.05], [0.9, -0.05], [1.0, 0.0]],
        load_torso_lean_rad: 0.0,
    };
}

impl Default for WalkConfig {
    fn default() -> Self {
        WalkConfig::DEFAULT
    }
}

/// The slowest gait's commanded speed (m/s).
pub fn min_speed_mps() -> f32 {
    GAITS.first().map_or(0.0, |g| g.speed)
}

/// The fastest speed a walk may be commanded (m/s): the issue's range ends at 1.2 m/s.
/// The library goes on beyond it ([`fastest_gait_mps`]) for the speed regulation: through
/// servos with a lag and a frame of latency (biped-sim) a gait walks slower than its
/// speed, by 0.12 m/s at 1.2, and a walk commanded at the top needs a faster gait.
pub const MAX_COMMAND_MPS: f32 = 1.2;

/// The fastest commandable speed (m/s): [`MAX_COMMAND_MPS`], or the fastest gait's
/// speed if the library ends below it.
pub fn max_speed_mps() -> f32 {
    MAX_COMMAND_MPS.min(fastest_gait_mps())
}

/// The fastest gait's commanded speed (m/s): the end of the speed regulation's range.
pub fn fastest_gait_mps() -> f32 {
    GAITS.last().map_or(0.0, |g| g.speed)
}

fn lerp(a: f32, b: f32, w: f32) -> f32 {
    a + (b - a) * w
}

/// The speed regulation's feed-forward at command `speed_mps` (m/s) from the knots of
/// [`WalkConfig::speed_feed_forward`]: linear between the knots around it, the end knots'
/// offsets beyond them; 0 for a NaN speed or a non-finite result.
fn speed_feed_forward(knots: &[[f32; 2]; 4], speed_mps: f32) -> f32 {
    let (Some(&[v_first, o_first]), Some(&[v_last, o_last])) = (knots.first(), knots.last()) else {
        return 0.0;
    };
    let ff = if speed_mps <= v_first {
        o_first
    } else if speed_mps >= v_last {
        o_last
    } else {
        let mut out = 0.0;
        for pair in knots.windows(2) {
            if let [[va, oa], [vb, ob]] = pair {
                let span = vb - va;
                if span > 0.0 && speed_mps >= *va && speed_mps <= *vb {
                    out = lerp(*oa, *ob, (speed_mps - va) / span);
                    break;
                }
            }
        }
        out
    };
    if ff.is_finite() {
        ff
    } else {
        0.0
    }
}

/// The gait for `speed_mps`: linear interpolation of every field between the two
/// neighbouring gaits of the library by speed; clamped to the library's range (a NaN
/// gives the slowest gait).
pub fn gait_for_speed(speed_mps: f32) -> Gait {
    let first = GAITS.first().copied();
    let Some(slowest) = first else {
        // The table is not empty (a compile-time constant); kept total.
        return Gait {
            speed: 0.0,
            design_speed: 0.0,
            step_length: 0.0,
            step_time: 0.0,
            theta_plus: 0.0,
            theta_minus: 0.0,
            rate_plus: 0.0,
            coeffs: [[0.0; 6]; 4],
        };
    };
    let v = clamp(speed_mps, min_speed_mps(), fastest_gait_mps());
    let mut out = slowest;
    for pair in GAITS.windows(2) {
        if let [a, b] = pair {
            if v >= a.speed && v <= b.speed {
                let span = b.speed - a.speed;
                let w = if span > 0.0 {
                    (v - a.speed) / span
                } else {
                    0.0
                };
                // The table's own gaits exactly at their speeds.
                if w <= 0.0 {
                    out = *a;
                    break;
                }
                if w >= 1.0 {
                    out = *b;
                    break;
                }
                let mut coeffs = a.coeffs;
                for (row, brow) in coeffs.iter_mut().zip(&b.coeffs) {
                    for (c, bc) in row.iter_mut().zip(brow) {
                        *c = lerp(*c, *bc, w);
                    }
                }
                out = Gait {
                    speed: lerp(a.speed, b.speed, w),
                    design_speed: lerp(a.design_speed, b.design_speed, w),
                    step_length: lerp(a.step_length, b.step_length, w),
                    step_time: lerp(a.step_time, b.step_time, w),
                    theta_plus: lerp(a.theta_plus, b.theta_plus, w),
                    theta_minus: lerp(a.theta_minus, b.theta_minus, w),
                    rate_plus: lerp(a.rate_plus, b.rate_plus, w),
                    coeffs,
                };
                break;
            }
        }
    }
    out
}

/// The state just after a touchdown on the gait's periodic orbit (`s = 0`, the design
/// phase rate), left leg in stance with its foot at `x = 0`, `sink_m` below the ground (the
/// compliant ground's static depth): where a walk launched mid-stride starts (a test rig,
/// or a robot released from a gantry).
pub fn post_impact_state<T: Trig>(
    model: &Model<T>,
    gait: &Gait,
    sink_m: f32,
) -> Result<State, ModelError> {
    let d = gait.desired(gait.theta_plus);
    let rate = gait.rate_plus;
    let [h0, h1, h2, h3] = d.h;
    let [d0, d1, d2, d3] = d.dh;
    let mut s = State {
        q: [0.0, 0.0, gait.theta_plus + h0 - 0.5 * h2, h0, h1, h2, h3],
        qd: [
            0.0,
            0.0,
            (1.0 + d0 - 0.5 * d2) * rate,
            d0 * rate,
            d1 * rate,
            d2 * rate,
            d3 * rate,
        ],
    };
    let k = model.kinematics(&s)?;
    let foot = k.left.foot;
    let [x0, y0, ..] = &mut s.q;
    *x0 = -foot.pos.x;
    *y0 = -foot.pos.y - sink_m;
    let [vx, vy, ..] = &mut s.qd;
    *vx = -foot.vel.x;
    *vy = -foot.vel.y;
    Ok(s)
}

/// The wanted outputs at a phase.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Desired {
    /// The normalised phase, clamped to `[0, 1]`.
    pub s: f32,
    /// `h(theta)` (rad).
    pub h: [f32; 4],
    /// `dh/dtheta`.
    pub dh: [f32; 4],
    /// `d^2h/dtheta^2` (1/rad).
    pub ddh: [f32; 4],
}

impl Gait {
    /// The virtual constraints and their derivatives in `theta` at phase `theta` (rad).
    pub fn desired(&self, theta: f32) -> Desired {
        let span = self.theta_minus - self.theta_plus;
        let inv = if span.abs() > 1e-6 { 1.0 / span } else { 0.0 };
        self.desired_at((theta - self.theta_plus) * inv)
    }

    /// The virtual constraints and their derivatives in `theta` at the normalised phase
    /// `s` (clamped to `[0, 1]`).
    pub fn desired_at(&self, s: f32) -> Desired {
        let span = self.theta_minus - self.theta_plus;
        let inv = if span.abs() > 1e-6 { 1.0 / span } else { 0.0 };
        let s = clamp(s, 0.0, 1.0);
        let mut d = Desired {
            s,
            ..Desired::default()
        };
        for (((h, dh), ddh), c) in
            d.h.iter_mut()
                .zip(d.dh.iter_mut())
                .zip(d.ddh.iter_mut())
                .zip(&self.coeffs)
        {
            let [v, d1, d2] = bezier::eval(c, s);
            *h = v;
            *dh = d1 * inv;
            *ddh = d2 * inv * inv;
        }
        d
    }

    /// The mean phase rate `(theta- - theta+) / step_time` (rad/s).
    pub fn mean_rate(&self) -> f32 {
        if self.step_time > 0.0 {
            (self.theta_minus - self.theta_plus) / self.step_time
        } else {
            0.0
        }
    }
}

/// The phase variable `alpha - beta_st + gamma_st / 2` of positions (rad) or of rates.
pub fn phase_variable(q: &[f32; DOF], stance: Leg) -> f32 {
    let [beta_st, _, gamma_st, _] = stance.joints();
    let get = |i: usize| q.get(i).copied().unwrap_or(0.0);
    get(idx::ALPHA) - get(beta_st) + 0.5 * get(gamma_st)
}

/// One walking tick's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct WalkOutput {
    /// Saturated joint moments (N m).
    pub torques: JointTorques,
    /// Joints whose moment was clipped, as bits `1 << Joint::index()`.
    pub saturated: u8,
    /// Joints whose moment was not finite before saturation (do not send if non-zero).
    pub non_finite: u8,
    /// The phase `s`.
    pub phase: f32,
    /// A touchdown was detected this tick (the legs have swapped).
    pub touchdown: bool,
    /// A stop was requested and this touchdown completes it: stand now.
    pub stopped: bool,
}

/// A finished step, measured from the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StepReport {
    /// Foot to foot at touchdown (m).
    pub length_m: f32,
    /// Touchdown to touchdown (s).
    pub time_s: f32,
    /// `length / time` (m/s).
    pub speed_mps: f32,
}

/// The walking controller's state across ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walker {
    cfg: WalkConfig,
    stance: Leg,
    gait: Gait,
    command_mps: f32,
    gait_speed_mps: f32,
    /// The speed the foot placement aims at (m/s): the gait's, or beyond the library.
    place_speed_mps: f32,
    /// The command as followed, moving toward it by a limited step at each touchdown (m/s).
    ramp_mps: f32,
    ticks_in_step: u32,
    stop_requested: bool,
    steps: u32,
    last_step: Option<StepReport>,
    /// The normalised phase, never decreasing within a step.
    phase: f32,
    /// Low-passed phase rate (rad/s).
    rate: f32,
    /// Low-passed hip velocity over the stance foot taken as pinned (m/s).
    hip_vel: f32,
    /// The step has not yet recorded where its outputs started.
    step_start_pending: bool,
    /// This step is the first from a stand.
    launching: bool,
    /// The phase at the step's start and the outputs' offsets from the references there
    /// (`[alpha, beta_sw, gamma_st, gamma_sw]`), blended out over the step.
    s0: f32,
    offset: [f32; 4],
    /// The outputs at the step's start.
    start: [f32; 4],
    /// The swing foot has lifted this step.
    lifted: bool,
    /// The speed regulation's offset on the foot placement's reference (m/s).
    vel_offset: f32,
    /// Joint angles of the last two ticks (`[beta_l, beta_r, gamma_l, gamma_r]`, rad),
    /// newest first, and how many are valid: the joint rates are differenced from
    /// them, as the servos' own filtered velocities lag by several milliseconds.
    angles: [[f32; 4]; 2],
    angles_valid: u8,
    /// The outputs' errors `reference - measured` of the last tick (rad).
    errors: [f32; 4],
    /// Orbital energy sum over mid-stance (m^2/s^2) and its sample count.
    energy_sum: f32,
    energy_n: u32,
    /// The swing foot's aim ahead of the hip this tick (m).
    x_fp: f32,
    /// The orbital energy by phase over the last step's first
    /// [`WalkConfig::push_off_phase`] (`ENERGY_BINS` bins of `s`, each its last sample,
    /// m^2/s^2; NaN where it had none), this step's, and bins per unit of `s`.
    energy_prev: [f32; ENERGY_BINS],
    energy_cur: [f32; ENERGY_BINS],
    energy_bin_scale: f32,
    /// Low-passed deviation of the orbital energy from the last step's at the same
    /// phase (m^2/s^2): a push since then.
    energy_dev: f32,
    /// The orbital energy of the last tick (m^2/s^2).
    energy_now: f32,
    /// The rear leg is pushing off this step, for this many ticks; it has pushed.
    push_off: bool,
    push_off_ticks: u32,
    push_off_done: bool,
    /// Steps left since a ramp down reached the slowest gait in which the speed
    /// regulation's offset is set to [`WalkConfig::slow_offset_mps`] once the plant
    /// walks that gait's orbit.
    slow_ff_pending: u32,
    /// Steps left in which the speed regulation holds that offset.
    slow_ff_hold: u32,
    /// The hip's height over the stance foot where the push-off began (m).
    push_off_hip_m: f32,
    /// Push-offs since the walk began.
    push_off_count: u32,
    /// The gait has not changed at the last touchdown (the energy profile is comparable).
    profile_steady: bool,
    /// Steps walked on a faster gait after a forward push since the walk began.
    forward_push_count: u32,
    /// The hip's speed over the stance foot at the last touchdown (m/s; NaN: none) and
    /// the gait's speed then (m/s).
    td_vel_ref: f32,
    td_vel_gait_mps: f32,
    /// This step walks a faster gait after a forward push (see
    /// [`WalkConfig::forward_push_speed_mps`]).
    boosted: bool,
    /// Started from a stand (see [`WalkConfig::forward_push_launch_steps`]).
    from_stand: bool,
    /// The hip's speed over the stance foot at the last touchdown whatever the gait
    /// (m/s; NaN: none) and the gait's speed then (m/s): the launch ramp's reference.
    launch_td_vel: f32,
    launch_td_gait_mps: f32,
    /// The torso's own tilt (rad) and the gyro bias frozen at the start (rad/s).
    tilt: f32,
    bias: f32,
    tilt_init: bool,
    /// The first tick takes the tilt from the line through the feet (both on the level
    /// ground just after a touchdown): a walk launched mid-stride.
    level_at_start: bool,
    /// While stopping, the gait's speed ramping down (m/s).
    stop_target_mps: f32,
    /// Stopping: at rest on the slowest gait, the rear foot being put down.
    settling: bool,
    /// Stopping: steps walked on the slowest gait.
    brake_steps: u32,
    /// The last level check's tilt error (rad).
    level_error: f32,
}

/// The stance foot's Jacobian rows `(dx/dq, dy/dq)` and `J' q'` (m/s^2).
fn foot_jacobian<T: Trig>(
    model: &Model<T>,
    t: &TrigTerms,
    s: &State,
    stance: Leg,
) -> ([f32; DOF], [f32; DOF], Vec2) {
    let p = model.params();
    let [beta, _, gamma, _] = stance.joints();
    let (thigh, shank) = match stance {
        Leg::Left => (t.thigh_l, t.shank_l),
        Leg::Right => (t.thigh_r, t.shank_r),
    };
    let get = |v: &[f32; DOF], i: usize| v.get(i).copied().unwrap_or(0.0);
    let ad = get(&s.qd, idx::ALPHA);
    let w1 = ad - get(&s.qd, beta);
    let w2 = w1 + get(&s.qd, gamma);
    let (sa, ca) = (t.alpha.sin, t.alpha.cos);
    let mut jx = [0.0f32; DOF];
    let mut jy = [0.0f32; DOF];
    let set = |v: &mut [f32; DOF], i: usize, x: f32| {
        if let Some(e) = v.get_mut(i) {
            *e = x;
        }
    };
    set(&mut jx, idx::X0, 1.0);
    set(&mut jy, idx::Y0, 1.0);
    let cx = p.l1 * thigh.cos + p.l2 * shank.cos;
    let sy = p.l1 * thigh.sin + p.l2 * shank.sin;
    set(&mut jx, idx::ALPHA, -p.r0 * ca - cx);
    set(&mut jy, idx::ALPHA, p.r0 * sa + sy);
    set(&mut jx, beta, cx);
    set(&mut jy, beta, -sy);
    set(&mut jx, gamma, -p.l2 * shank.cos);
    set(&mut jy, gamma, p.l2 * shank.sin);
    let jdqd = Vec2::new(
        p.r0 * sa * ad * ad + p.l1 * thigh.sin * w1 * w1 + p.l2 * shank.sin * w2 * w2,
        p.r0 * ca * ad * ad + p.l1 * thigh.cos * w1 * w1 + p.l2 * shank.cos * w2 * w2,
    );
    (jx, jy, jdqd)
}

/// The joint rows of the inverse dynamics, `M = (A q'')_joint - b_joint - (J^T F)_joint`
/// (N m, `[beta_l, beta_r, gamma_l, gamma_r]`), from `A q''`, the right-hand side `b` with
/// no moments and no foot forces, and the stance foot's Jacobian rows and force: what
/// [`Model::inverse_dynamics`] gives, without recomputing `A` and `b`.
fn joint_moments(
    aqdd: &[f32; DOF],
    b0: &[f32; DOF],
    jx: &[f32; DOF],
    jy: &[f32; DOF],
    force: Vec2,
) -> [f32; 4] {
    let mut out = [0.0f32; 4];
    for (o, &j) in out
        .iter_mut()
        .zip(&[idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R])
    {
        let get = |v: &[f32; DOF]| v.get(j).copied().unwrap_or(0.0);
        *o = get(aqdd) - get(b0) - get(jx) * force.x - get(jy) * force.y;
    }
    out
}

/// The pinned-foot inverse dynamics along the gait: the joint moments, the accelerations
/// `q''` and the stance foot's force.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pinned {
    /// `[beta_l, beta_r, gamma_l, gamma_r]` (N m).
    torques: [f32; 4],
    /// `q''` (m/s^2, rad/s^2).
    qdd: [f32; DOF],
    /// The stance foot's force (N).
    force: Vec2,
    /// The nominal velocities the dynamics were evaluated at (`state` with the outputs'
    /// and the torso's rates along the gait).
    nominal: State,
}

/// The feed-forward at the positions of `state` (trig terms `t`), the outputs moving along
/// the gait at phase rate `rate`: `q'' = p + E u` with `u = [x0'', y0'', theta'']` (the
/// outputs' accelerations `p` at `theta'' = 0` and their slopes `E`), and the stance foot's
/// force `F`, from the base rows of `A q'' - J^T F = b` and the pinned foot `J q'' =
/// -J' q'`; then the joint rows give the moments.
///
/// That 5x5 system is solved in closed form from its structure: `J` has unit `x0` and `y0`
/// entries and `A[x][x] = A[y][y]` is the total mass `m` with `A[x][y] = 0`, so the two
/// foot rows give `x0''` and `y0''` in `theta''`, the `x0` and `y0` base rows then give
/// `F` in `theta''`, and the torso row leaves one scalar equation for `theta''` (its
/// coefficient is the angular inertia of the chain about the pinned foot along the gait).
/// The products with `A` use only its entries that the non-zero components meet
/// (`p` and `E`'s torso column vanish on `x0` and `y0`). `None` if that coefficient is
/// within 1e-9 of zero or a result is not finite.
fn pinned_feed_forward<T: Trig>(
    model: &Model<T>,
    t: &TrigTerms,
    state: &State,
    d: &Desired,
    rate: f32,
    stance: Leg,
) -> Option<Pinned> {
    let joints = stance.joints();
    let [j_bst, _, j_gst, _] = joints;
    let [dh0, _, dh2, _] = d.dh;
    // Nominal velocities of the outputs and the torso (the base's do not enter `b` or
    // `J' q'`).
    let mut s = *state;
    for (&j, dh) in joints.iter().zip(&d.dh) {
        if let Some(v) = s.qd.get_mut(j) {
            *v = dh * rate;
        }
    }
    // alpha = theta + beta_st - gamma_st / 2, so
    // alpha'' = (c0 - c2 / 2) + (1 + dh0 - dh2 / 2) theta''.
    let ea = 1.0 + dh0 - 0.5 * dh2;
    if let Some(v) = s.qd.get_mut(idx::ALPHA) {
        *v = ea * rate;
    }
    let rate2 = rate * rate;
    let [c0, _, c2, _] = d.ddh.map(|x| x * rate2);
    // `p` and `E`'s torso column, on `[alpha, beta_l, beta_r, gamma_l, gamma_r]`.
    let mut p = [0.0f32; DOF];
    let mut e = [0.0f32; DOF];
    if let (Some(pa), Some(ee)) = (p.get_mut(idx::ALPHA), e.get_mut(idx::ALPHA)) {
        *pa = c0 - 0.5 * c2;
        *ee = ea;
    }
    for ((&j, ddh), dh) in joints.iter().zip(&d.ddh).zip(&d.dh) {
        if let Some(v) = p.get_mut(j) {
            *v = ddh * rate2;
        }
        if let Some(v) = e.get_mut(j) {
            *v = *dh;
        }
    }
    let a = model.mass_matrix(t);
    let b0 = model.rhs(t, &s.qd, &JointTorques::ZERO, &FootForces::default());
    let (jx, jy, jdqd) = foot_jacobian(model, t, &s, stance);
    let get = |v: &[f32; DOF], i: usize| v.get(i).copied().unwrap_or(0.0);
    // The base rows of `A w` for `w` zero on `x0`, `y0`.
    let base_rows = |w: &[f32; DOF]| {
        let [_, _, wa, wbl, wbr, wgl, wgr] = *w;
        [
            a.x_a * wa + a.x_bl * wbl + a.x_br * wbr + a.x_gl * wgl + a.x_gr * wgr,
            a.y_a * wa + a.y_bl * wbl + a.y_br * wbr + a.y_gl * wgl + a.y_gr * wgr,
            a.a_a * wa + a.a_bl * wbl + a.a_br * wbr + a.a_gl * wgl + a.a_gr * wgr,
        ]
    };
    // The foot rows' products with `w`: `J` is non-zero on `alpha`, `beta_st`, `gamma_st`
    // beyond its unit base entries.
    let foot_rows = |w: &[f32; DOF]| {
        let (wa, wb, wg) = (get(w, idx::ALPHA), get(w, j_bst), get(w, j_gst));
        (
            get(&jx, idx::ALPHA) * wa + get(&jx, j_bst) * wb + get(&jx, j_gst) * wg,
            get(&jy, idx::ALPHA) * wa + get(&jy, j_bst) * wb + get(&jy, j_gst) * wg,
        )
    };
    let [ap_x, ap_y, ap_a] = base_rows(&p);
    let [ae_x, ae_y, ae_a] = base_rows(&e);
    let (jp_x, jp_y) = foot_rows(&p);
    let (kx, ky) = foot_rows(&e);
    let m = a.xx;
    let (jxa, jya) = (get(&jx, idx::ALPHA), get(&jy, idx::ALPHA));
    // Right-hand sides: base rows `b0 - A p`, foot rows `-J' q' - J p`.
    let r0 = get(&b0, idx::X0) - ap_x;
    let r1 = get(&b0, idx::Y0) - ap_y;
    let r2 = get(&b0, idx::ALPHA) - ap_a;
    let r3 = -jdqd.x - jp_x;
    let r4 = -jdqd.y - jp_y;
    // Foot rows: x0'' = r3 - kx theta'', y0'' = r4 - ky theta''. Base x0, y0 rows:
    // F = F0 + F1 theta''.
    let (fx0, fx1) = (m * r3 - r0, ae_x - m * kx);
    let (fy0, fy1) = (m * r4 - r1, ae_y - m * ky);
    // Torso row.
    let inertia = ae_a - a.x_a * kx - a.y_a * ky - jxa * fx1 - jya * fy1;
    if !(inertia.abs() > 1e-9) {
        return None;
    }
    let rhs = r2 - a.x_a * r3 - a.y_a * r4 + jxa * fx0 + jya * fy0;
    let ua = rhs / inertia;
    let force = Vec2::new(fx0 + fx1 * ua, fy0 + fy1 * ua);
    let mut qdd = p;
    for (q, ei) in qdd.iter_mut().zip(&e) {
        *q += ua * ei;
    }
    // (`idx::X0`, `idx::Y0` lead `q`.)
    let [x, y, ..] = &mut qdd;
    *x = r3 - kx * ua;
    *y = r4 - ky * ua;
    let torques = joint_moments(&a.mul_vec(&qdd), &b0, &jx, &jy, force);
    (torques.iter().all(|v| v.is_finite()) && force.x.is_finite() && force.y.is_finite()).then_some(
        Pinned {
            torques,
            qdd,
            force,
            nominal: s,
        },
    )
}

/// The nominal torso angle at a phase: `alpha = theta + h_0 - h_2 / 2` (rad), and its
/// derivative in `theta`.
fn nominal_alpha(gait: &Gait, d: &Desired) -> (f32, f32) {
    let [h0, _, h2, _] = d.h;
    let [dh0, _, dh2, _] = d.dh;
    let theta = gait.theta_plus + d.s * (gait.theta_minus - gait.theta_plus);
    (theta + h0 - 0.5 * h2, 1.0 + dh0 - 0.5 * dh2)
}

impl Walker {
    /// A walker for `command_mps` (clamped to the library), `stance` on the ground: the
    /// swing leg takes the first step.
    pub fn new(cfg: WalkConfig, stance: Leg, command_mps: f32) -> Self {
        let v = clamp(command_mps, min_speed_mps(), max_speed_mps());
        let gait = gait_for_speed(v);
        Walker {
            cfg,
            stance,
            gait,
            command_mps: v,
            gait_speed_mps: v,
            place_speed_mps: v,
            ramp_mps: v,
            ticks_in_step: 0,
            stop_requested: false,
            steps: 0,
            last_step: None,
            phase: 0.0,
            rate: gait.rate_plus,
            hip_vel: v,
            step_start_pending: true,
            launching: false,
            s0: 0.0,
            offset: [0.0; 4],
            start: [0.0; 4],
            lifted: false,
            vel_offset: 0.0,
            angles: [[0.0; 4]; 2],
            angles_valid: 0,
            errors: [0.0; 4],
            energy_sum: 0.0,
            energy_n: 0,
            x_fp: 0.0,
            energy_prev: [f32::NAN; ENERGY_BINS],
            energy_cur: [f32::NAN; ENERGY_BINS],
            energy_bin_scale: ENERGY_BINS as f32 / cfg.push_off_phase.max(0.05),
            energy_dev: 0.0,
            energy_now: 0.0,
            push_off: false,
            push_off_ticks: 0,
            push_off_done: false,
            slow_ff_pending: 0,
            slow_ff_hold: 0,
            push_off_hip_m: 0.0,
            push_off_count: 0,
            profile_steady: false,
            forward_push_count: 0,
            td_vel_ref: f32::NAN,
            td_vel_gait_mps: 0.0,
            boosted: false,
            from_stand: false,
            launch_td_vel: f32::NAN,
            launch_td_gait_mps: 0.0,
            tilt: 0.0,
            bias: 0.0,
            tilt_init: false,
            level_at_start: false,
            stop_target_mps: v,
            settling: false,
            brake_steps: 0,
            level_error: 0.0,
        }
    }

    /// A walker starting from a double-support stand. The REAR foot (smaller `x`) is the
    /// stance foot and the front leg swings first: the centre of mass is then ahead of
    /// the stance foot and falls forward over it, which gives the first step its phase
    /// rate (from the front foot the body would fall back). The first step blends the
    /// outputs from the standing pose into the gait and bends the swing knee to lift the
    /// front foot.
    pub fn from_stand(cfg: WalkConfig, est: &Estimate, command_mps: f32) -> Self {
        let k = &est.kinematics;
        let stance = if k.left.foot.pos.x <= k.right.foot.pos.x {
            Leg::Left
        } else {
            Leg::Right
        };
        // A start takes the `launch_speed_mps` gait (0.5 m/s): the faster crouched gaits'
        // long first step lands too far ahead for the slow body to vault over.
        let v = clamp(command_mps, min_speed_mps(), max_speed_mps());
        let launch = clamp(cfg.launch_speed_mps, min_speed_mps(), max_speed_mps());
        let mut w = Walker::new(cfg, stance, launch);
        w.command_mps = v;
        // The command ramp starts at the launch gait and moves to the command by
        // `command_step_mps` a step (down only after `settle_steps`, see `touchdown`).
        // Holding the launch as an offset of the speed regulation instead left it to the
        // integral, at `speed_gain` of the step speed error a step: 20-30 steps to reach
        // 0.8-1.0 m/s through biped-sim (0.8 m/s walked at 0.73 on the mean, 0.3 at 0.37).
        w.ramp_mps = launch;
        w.launching = true;
        w.from_stand = true;
        w.rate = 0.0;
        w.hip_vel = 0.0;
        w
    }

    /// For a walk launched mid-stride just after a touchdown, both feet on the level
    /// ground (a gantry's release on the gait's orbit, [`post_impact_state`]): the first
    /// tick takes the torso tilt from the line through the feet instead of the estimator's
    /// first tilt, which starts upright (0 rad) when the accelerometer reads the body's
    /// own acceleration, as much as 0.41 rad off on the 1.2 m/s gait's orbit.
    pub fn level_at_start(&mut self) {
        self.level_at_start = true;
    }

    /// Sets the speed command (clamped to the command range, [`min_speed_mps`] to
    /// [`max_speed_mps`]; NaN is ignored: the
    /// caller validates commands before they get here). It applies from the next step.
    pub fn set_command(&mut self, command_mps: f32) {
        if command_mps.is_finite() {
            self.command_mps = clamp(command_mps, min_speed_mps(), max_speed_mps());
        }
    }

    /// Asks to stop: the gait slows by [`WalkConfig::stop_decel_mps`] a step to the
    /// slowest, where the walk stops once the body has come to rest (see
    /// [`WalkConfig::stop_rest_speed_mps`]), or at the latest at a touchdown
    /// [`WalkConfig::stop_brake_steps`] steps into the slowest gait.
    pub fn request_stop(&mut self) {
        if !self.stop_requested {
            self.stop_requested = true;
            // The ramp runs on the grid `slowest + 0.01 + k * stop_decel_mps` below the
            // gait's speed: it ends on a whole `stop_decel_mps` from the 0.41 m/s gait's
            // longer step, which the slowest gait's first step brakes from. (Ending on a
            // small decrement, 0.36 -> 0.30 m/s, the slowest gait walks on at 0.4 m/s,
            // its hip never below 0.28 m/s over mid-stance, and never comes to rest.)
            // From a gait below about 0.51 m/s (`k < 2`; the f32 quotient puts the 0.51
            // gait itself there too) the ramp starts at 0.61 instead, above
            // the gait: the stop then walks a step each on the 0.51 and 0.41 gaits before
            // the slowest, as every stop from 0.7 m/s and faster does on its way down.
            // Their steps are longer (about 0.43 and 0.36 m, against 0.20 m on the
            // slowest gait) and the body comes to rest on the slowest gait's first step
            // after them. (From 0.5 m/s or below straight onto the slowest gait the walk
            // goes on at about 0.41 m/s, its hip never slower than 0.07-0.13 m/s with the
            // rear foot behind. Through the 0.41 gait alone, a start at 0.51, 0.3 m/s
            // walked on the same way on 10 of 10 seeds and 7 of 20 stops from 0.4-0.5 m/s
            // fell.)
            let lo = min_speed_mps() + STOP_GRID_OFFSET_MPS;
            let decel = self.cfg.stop_decel_mps;
            let k = if decel > 0.0 {
                ((self.gait_speed_mps - lo) / decel).max(0.0) as u32
            } else {
                0
            };
            // `k` saturates for a tiny `stop_decel_mps`: no `k + 1` here.
            self.stop_target_mps = if k < STOP_LOW_START_K - 1 {
                lo + decel * STOP_LOW_START_K as f32
            } else {
                (lo + decel * k as f32).min(self.gait_speed_mps)
            };
        }
    }

    /// Whether a stop's ramp has come down to the slowest gait; at once without a ramp
    /// (a `stop_decel_mps` that is not positive, or NaN), so that the forced stop after
    /// [`WalkConfig::stop_brake_steps`] still comes.
    fn stop_ramp_done(&self) -> bool {
        let decel = self.cfg.stop_decel_mps;
        !(decel > 0.0) || self.stop_target_mps <= min_speed_mps() + 0.5 * decel
    }

    /// The stance leg.
    pub fn stance(&self) -> Leg {
        self.stance
    }

    /// The current step's gait.
    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// Steps completed.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The last finished step.
    pub fn last_step(&self) -> Option<StepReport> {
        self.last_step
    }

    /// The speed the gait is interpolated at (m/s).
    pub fn gait_speed_mps(&self) -> f32 {
        self.gait_speed_mps
    }

    /// The speed regulation's integral offset on the foot placement's velocity reference
    /// (m/s; [`WalkConfig::speed_feed_forward`] comes on top of it).
    pub fn velocity_offset_mps(&self) -> f32 {
        self.vel_offset
    }

    /// The tilt error the last level check found after a touchdown (rad).
    pub fn level_error(&self) -> f32 {
        self.level_error
    }

    /// The gyro bias the Walker's tilt integrates with (rad/s, `rate = bias - gyro`).
    pub fn gyro_bias(&self) -> f32 {
        self.bias
    }

    /// The Walker's own torso tilt (rad).
    pub fn tilt(&self) -> f32 {
        self.tilt
    }

    /// The outputs' errors `reference - measured` of the last tick, `[alpha (torso,
    /// world frame), beta_sw, gamma_st, gamma_sw]` (rad).
    pub fn output_errors(&self) -> [f32; 4] {
        self.errors
    }

    /// Where the swing foot was aimed ahead of the hip in the last tick (m).
    pub fn foot_aim_m(&self) -> f32 {
        self.x_fp
    }

    /// The orbital energy's deviation from the last step's at the same phase, low-passed
    /// (m^2/s^2; negative: slower than the step before, as after a backward push).
    pub fn energy_deviation(&self) -> f32 {
        self.energy_dev
    }

    /// The orbital energy `v^2 - omega^2 d^2` of the hip over the stance foot in the last
    /// tick (m^2/s^2).
    pub fn orbital_energy(&self) -> f32 {
        self.energy_now
    }

    /// Push-offs since the walk began (see [`WalkConfig::push_off_energy`]).
    pub fn push_offs(&self) -> u32 {
        self.push_off_count
    }

    /// Steps walked on a faster gait after a forward push since the walk began (see
    /// [`WalkConfig::forward_push_speed_mps`]).
    pub fn forward_push_steps(&self) -> u32 {
        self.forward_push_count
    }

    /// The rear leg is pushing off (see [`WalkConfig::push_off_energy`]).
    pub fn pushing_off(&self) -> bool {
        self.push_off
    }

    /// The normalised phase of the current step (never decreasing within it).
    pub fn phase(&self) -> f32 {
        self.phase
    }

    /// The feed-forward: the model's inverse dynamics along the gait at the estimated
    /// positions, with the outputs' nominal velocities and accelerations at phase rate
    /// `rate` (no feedback, so no noisy velocity enters the solve), the stance foot
    /// pinned ([`pinned_feed_forward`]).
    fn feed_forward<T: Trig>(
        &self,
        model: &Model<T>,
        t: &TrigTerms,
        state: &State,
        d: &Desired,
        rate: f32,
    ) -> Result<[f32; 4], ModelError> {
        pinned_feed_forward(model, t, state, d, rate, self.stance)
            .map(|p| p.torques)
            .ok_or(ModelError::NonFiniteResult)
    }

    /// One tick: moments for the estimate, then touchdown detection and the leg swap.
    ///
    /// Joint-space PD on the outputs (torso in the world frame through the stance hip,
    /// the stance knee, the swing hip and knee) about the gait's references at the
    /// phase, plus the inverse-dynamics feed-forward along the gait.
    pub fn tick<T: Trig>(
        &mut self,
        model: &Model<T>,
        ctrl: &ControllerConfig,
        est: &Estimate,
        period_s: f32,
    ) -> Result<WalkOutput, ModelError> {
        self.tick_with(model, ctrl, est, &model.trig_terms(&est.state.q), period_s)
    }

    /// [`Walker::tick`] with the trigonometric terms `est_trig` of `est.state.q` at hand
    /// (the estimator's, [`crate::estimator::Estimator::trig_terms`], from the same
    /// model's backend): the same result, with the joints' terms taken from them instead
    /// of evaluated again (the Walker's own torso tilt is evaluated).
    // Never inlined: `Robot::run` is its one caller, and inlined there it merges the
    // walker's frame and registers into every tick's (on the M4F: the tick's stack 1448
    // -> 1840 B, a standing tick 40 instructions and a walking one 120 more).
    #[inline(never)]
    pub fn tick_with<T: Trig>(
        &mut self,
        model: &Model<T>,
        ctrl: &ControllerConfig,
        est: &Estimate,
        est_trig: &TrigTerms,
        period_s: f32,
    ) -> Result<WalkOutput, ModelError> {
        let cfg = &self.cfg;
        let get = |v: &[f32; DOF], i: usize| v.get(i).copied().unwrap_or(0.0);

        // 0. The torso's own tilt: the gyro with the bias frozen at the walk's start,
        //    pulled slowly toward the estimator's tilt. The estimator's corrections
        //    (feet taken as both down while the swing foot is still above the ground,
        //    the accelerometer through the impacts) jolt its tilt and bias by several
        //    hundredths of a radian at each touchdown; averaged over steps they are right.
        if !self.tilt_init {
            self.tilt_init = true;
            self.tilt = get(&est.state.q, idx::ALPHA);
            self.bias = est.gyro_bias;
            if self.level_at_start {
                // The rear foot's height over the stance foot, over their distance, is the
                // tilt's error (as in the level check after each touchdown).
                let k = &est.kinematics;
                let (st, sw) = match self.stance {
                    Leg::Left => (k.left.foot.pos, k.right.foot.pos),
                    Leg::Right => (k.right.foot.pos, k.left.foot.pos),
                };
                let d = sw - st;
                if d.x < -0.1 {
                    self.tilt -= crate::math::atan2(d.y, -d.x);
                }
            }
        }
        let tilt_rate = get(&est.state.qd, idx::ALPHA) + self.bias - est.gyro_bias;
        let pull = clamp(cfg.tilt_crossover_rad_s * period_s, 0.0, 1.0);
        self.tilt += tilt_rate * period_s;
        self.tilt += pull * (get(&est.state.q, idx::ALPHA) - self.tilt);
        // (Evaluated once: the tick's trig terms and the turn below.)
        let tilt_sc = {
            let (sin, cos) = T::sin_cos(self.tilt);
            SinCos { sin, cos }
        };
        let mut own = est.state;
        if let (Some(a), Some(ad)) = (own.q.get_mut(idx::ALPHA), own.qd.get_mut(idx::ALPHA)) {
            *a = self.tilt;
            *ad = tilt_rate;
        }
        let s = &own;
        let joints = self.stance.joints();
        let [j_bst, j_bsw, j_gst, j_gsw] = joints;
        let k = &est.kinematics;
        let (st, sw) = match self.stance {
            Leg::Left => (k.left.foot, k.right.foot),
            Leg::Right => (k.right.foot, k.left.foot),
        };
        // The estimate's points relative to the stance foot, turned with the body by the
        // tilt difference `delta` (a body turned by `+delta` turns its vectors by
        // `-delta`); the rates' own change with `delta'` is left out. `delta = tilt -
        // alpha_est` by the angle-difference identity from the two angles' terms.
        let SinCos { sin: sd, cos: cd } = tilt_sc.minus(est_trig.alpha);
        let turn = |v: Vec2| Vec2::new(v.x * cd + v.y * sd, v.y * cd - v.x * sd);
        let sw_rel = turn(sw.pos - st.pos);
        let sw_rel_vel = turn(sw.vel - st.vel);
        let hip_rel = turn(k.hip.pos - st.pos);
        let gait = self.gait;
        let span = gait.theta_minus - gait.theta_plus;
        let inv = if span.abs() > 1e-6 { 1.0 / span } else { 0.0 };

        // Joint rates: the angles differenced over two periods (1 ms of lag, the
        // encoder's step over 2 ms of noise), the servos' velocities until there are two.
        let now = [
            get(&s.q, idx::BETA_L),
            get(&s.q, idx::BETA_R),
            get(&s.q, idx::GAMMA_L),
            get(&s.q, idx::GAMMA_R),
        ];
        let mut qd = s.qd;
        if self.angles_valid >= 2 && period_s > 0.0 {
            let [_, older] = self.angles;
            for ((&j, n), o) in [idx::BETA_L, idx::BETA_R, idx::GAMMA_L, idx::GAMMA_R]
                .iter()
                .zip(&now)
                .zip(&older)
            {
                if let Some(v) = qd.get_mut(j) {
                    *v = (n - o) / (2.0 * period_s);
                }
            }
        }
        let [newest, _] = self.angles;
        self.angles = [now, newest];
        self.angles_valid = self.angles_valid.saturating_add(1).min(2);
        let measured_rate = [
            get(&s.qd, idx::ALPHA),
            get(&qd, j_bsw),
            get(&qd, j_gst),
            get(&qd, j_gsw),
        ];

        // 1. Phase, from the joints and the torso REFERENCE (a tilt-estimate error does
        //    not move it), never backward; the rate from the estimate, low-passed and
        //    kept at least a fraction of the gait's mean rate.
        // (Taking it with the torso's reference instead of its estimate stalls where the
        // gait's torso angle rises with the phase about as fast as the phase.)
        let theta = phase_variable(&s.q, self.stance);
        let rate_meas = phase_variable(&qd, self.stance);
        let tc = cfg.rate_time_constant_s.max(period_s);
        let a = clamp(period_s / tc, 0.0, 1.0);
        self.rate += a * (rate_meas - self.rate);
        // The hip's velocity over the stance foot taken as pinned (the base velocity
        // cancels): the estimator's odometry mixes in a foot still taken to be down.
        // From the stance leg's joint rates (differenced) and the gyro:
        // `x_hip - x_foot = l1 sin(thigh) + l2 sin(shank)`, thigh `= alpha - beta_st`,
        // shank `= thigh + gamma_st`.
        let pm = model.params();
        // One set of trig terms for the tick (the feed-forward's too): the estimate's
        // joints, the Walker's tilt.
        let trig = est_trig.with_alpha(tilt_sc);
        let (c_th, c_sh) = match self.stance {
            Leg::Left => (trig.thigh_l.cos, trig.shank_l.cos),
            Leg::Right => (trig.thigh_r.cos, trig.shank_r.cos),
        };
        let w_th = get(&s.qd, idx::ALPHA) - get(&qd, j_bst);
        let v_hip = (pm.l1 * c_th + pm.l2 * c_sh) * w_th + pm.l2 * c_sh * get(&qd, j_gst);
        let av = clamp(
            period_s / cfg.velocity_time_constant_s.max(period_s),
            0.0,
            1.0,
        );
        self.hip_vel += av * (v_hip - self.hip_vel);
        let mean_rate = gait.mean_rate();
        let rate = clamp(
            self.rate,
            cfg.min_rate_fraction * mean_rate,
            cfg.max_rate_fraction * mean_rate.max(0.1),
        );
        let s_meas = clamp((theta - gait.theta_plus) * inv, 0.0, 1.0);
        if s_meas > self.phase {
            self.phase = s_meas;
        }
        let d = gait.desired_at(self.phase);
        let (alpha_nom, dalpha_nom) = nominal_alpha(&gait, &d);
        let [h0, h1, h2, h3] = d.h;
        let _ = h0;
        let [_, dh1, dh2, dh3] = d.dh;
        let mut nominal = [alpha_nom, h1, h2, h3];
        // (Skipped at 0: the walk without a load keeps its bits.)
        if cfg.load_torso_lean_rad != 0.0 {
            nominal[0] += cfg.load_torso_lean_rad;
        }
        let nominal_rate = [dalpha_nom * rate, dh1 * rate, dh2 * rate, dh3 * rate];
        let measured = [
            get(&s.q, idx::ALPHA),
            get(&s.q, j_bsw),
            get(&s.q, j_gst),
            get(&s.q, j_gsw),
        ];
        // 2. The step's start: the outputs' offsets from the references, blended out
        //    over the step (from a stand, over the whole first step).
        if self.step_start_pending {
            self.step_start_pending = false;
            self.s0 = self.phase;
            self.start = measured;
            for ((o, m), n) in self.offset.iter_mut().zip(&measured).zip(&nominal) {
                *o = m - n;
            }
        }
        let blend_span = if self.launching {
            (1.0 - self.s0).max(0.05)
        } else {
            0.5
        };
        let b = clamp((self.phase - self.s0) / blend_span, 0.0, 1.0);
        let db = if b < 1.0 {
            rate * inv / blend_span
        } else {
            0.0
        };
        let mut reference = nominal;
        // Below the library's slowest gait the torso leans back by
        // `torso_lean_rad_per_mps` times the speed still asked for: that gait walks at
        // 0.42 m/s in closed loop (and on the true state), the lean slows it to 0.30.
        // (At the fast end the same lean forward makes the speed oscillate, 1.1-1.3 m/s.)
        if let Some(r0) = reference.first_mut() {
            let below = (self.place_speed_mps - self.gait_speed_mps).min(0.0);
            *r0 += cfg.torso_lean_rad_per_mps * below;
        }
        let mut reference_rate = nominal_rate;
        for (((r, rd), o), i) in reference
            .iter_mut()
            .zip(reference_rate.iter_mut())
            .zip(&self.offset)
            .zip(0..4)
        {
            // From a stand the torso and the stance knee keep their pose through the
            // first step (the next step blends them in): only the swing leg moves, so
            // the body falls forward over the stance foot without a push up.
            if self.launching && (i == 2 || (i == 0 && !cfg.launch_torso_blend)) {
                *r = self.start.get(i).copied().unwrap_or(*r);
                *rd = 0.0;
            } else {
                *r += (1.0 - b) * o;
                *rd -= db * o;
            }
        }
        if self.launching {
            let [_, _, _, r3] = &mut reference;
            // Lift early, and be extended again before the foot comes down.
            let bl = clamp(b * (1.0 / 0.6), 0.0, 1.0);
            *r3 += cfg.launch_clearance_rad * 4.0 * bl * (1.0 - bl);
        }

        // 3. Foot placement on the linear inverted pendulum over the stance foot: its
        //    orbital energy `E = v^2 - omega^2 d^2` (hip velocity `v`, hip `d` ahead of
        //    the foot) is averaged over mid-stance, where the estimate is calm, then
        //    fixed for the step. The swing foot is aimed at the gait's half step `L / 2`
        //    ahead of the hip, moved by the difference between the touchdown speed that
        //    `E` gives and the one the wanted mid-stance speed gives:
        //    `x = L/2 + (sqrt(E + omega^2 L^2/4) - sqrt(v_w^2 + omega^2 L^2/4)) / omega`
        //    (forward when too fast: the next step starts slower).
        let pm = model.params();
        let z = hip_rel.y.max(0.3);
        let omega2 = pm.g / z;
        let e_now = {
            let d_hip = hip_rel.x;
            self.hip_vel * self.hip_vel - omega2 * d_hip * d_hip
        };
        self.energy_now = e_now;
        if (cfg.energy_phase_lo..=cfg.energy_phase_hi).contains(&self.phase) && !self.launching {
            self.energy_sum += e_now;
            self.energy_n = self.energy_n.saturating_add(1);
        }
        // The energy is not constant over a step on this crouched walker (at 0.8 m/s it
        // falls by about 0.5 m^2/s^2 from mid-stance to the touchdown): a push is seen as
        // a deviation from the last step's energy at the same phase, over the part of the
        // step where a push-off may act (`ENERGY_BINS` bins of `s`, each holding its
        // last sample, interpolated between the bins' ends; nothing is done later in the
        // step, which keeps the tick's cost where the foot placement adds its own).
        if !self.launching && self.phase < cfg.push_off_phase {
            let fb = self.phase * self.energy_bin_scale;
            if let Some(e) = self.energy_cur.get_mut((fb as usize).min(ENERGY_BINS - 1)) {
                *e = e_now;
            }
            let x = fb - 1.0;
            let i = (x.max(0.0) as usize).min(ENERGY_BINS - 1);
            let lo = self.energy_prev.get(i).copied().unwrap_or(f32::NAN);
            let hi = self.energy_prev.get(i + 1).copied().unwrap_or(lo);
            let hi = if hi.is_finite() { hi } else { lo };
            let prev = lo + (hi - lo) * clamp(x - i as f32, 0.0, 1.0);
            // A non-finite energy now would stick in the filter until the next touchdown.
            if prev.is_finite() && e_now.is_finite() {
                let tc = cfg.energy_dev_time_constant_s.max(period_s);
                self.energy_dev +=
                    clamp(period_s / tc, 0.0, 1.0) * (e_now - prev - self.energy_dev);
            }
        }
        // The placement aims at the regulated speed, which may lie beyond the library's
        // ends (the end gaits walk slower or faster than their speed in closed loop).
        let target = self.place_speed_mps;
        let half = 0.5 * gait.step_length;
        let from = if self.launching {
            self.s0
        } else {
            cfg.energy_phase_hi
        };
        // Stopping, on the slowest gait: the rest and the rear foot put down, below.
        let braking = self.stop_requested && self.stop_ramp_done();
        let gain = if self.launching {
            cfg.launch_placement_gain
        } else if self.stop_requested {
            // A walk that goes on at the slowest gait brakes harder step by step.
            (cfg.stop_placement_gain + cfg.stop_gain_step * self.brake_steps as f32).min(1.0)
        } else {
            cfg.placement_gain
        };
        let w = gain * clamp((self.phase - from) * 4.0, 0.0, 1.0);
        // (Only worked out when it acts: it costs a few hundred instructions.)
        let mut x_fp = half;
        if w > 0.0 {
            // From a stand the step starts late in the phase: the energy is the current one.
            let energy = if self.launching {
                let d_hip = hip_rel.x;
                Some(self.hip_vel * self.hip_vel - omega2 * d_hip * d_hip)
            } else if self.energy_n > 0 && self.phase > cfg.energy_phase_hi {
                Some(self.energy_sum / self.energy_n as f32)
            } else {
                None
            };
            x_fp = if let Some(e) = energy {
                // Stopping: aim for a walk that comes to rest over the next foot.
                let vw = if self.stop_requested {
                    0.0
                } else {
                    (cfg.mid_speed_ratio * target).max(0.0)
                };
                let w2h2 = omega2 * half * half;
                let omega = crate::math::sqrt(omega2);
                let shift = (crate::math::sqrt((e + w2h2).max(0.0))
                    - crate::math::sqrt(vw * vw + w2h2))
                    / omega.max(1.0);
                half + clamp_abs(shift, cfg.max_placement_m)
            } else {
                half
            };
            let [_, _, _, g_sw] = reference;
            let (_, cg) = T::sin_cos(g_sw);
            let leg = crate::math::sqrt(pm.l1 * pm.l1 + pm.l2 * pm.l2 + 2.0 * pm.l1 * pm.l2 * cg);
            let inv_leg = 1.0 / leg.max(0.1);
            let asin = |r: f32| {
                let r = clamp(r, -0.95, 0.95);
                crate::math::atan2(r, crate::math::sqrt(1.0 - r * r))
            };
            // The leg axis at `-asin(x / leg)` from vertical; beta moves opposite to it.
            let dbeta = asin(x_fp * inv_leg) - asin(half * inv_leg);
            let [_, r1, _, _] = &mut reference;
            *r1 += w * dbeta;
        }
        self.x_fp = x_fp;

        // 3b. Push-off: a backward push near a touchdown leaves the body too slow to
        //    vault over the new stance foot: it stalls before mid-stance and the crouched
        //    stance knee gives way, and no foot placement acts before the next step.
        //    While the rear foot is still on or near the ground behind the hip, its leg
        //    can help within the step: its load behind the stance foot turns the body
        //    forward about that foot, and extending its knee pushes the hip on. So early
        //    in a step whose orbital energy lies well below the last step's at the same
        //    phase (and below what the wanted mid-stance speed needs), the swing knee
        //    extends instead of lifting (the swing hip lets the thigh turn about the
        //    planted foot), until the energy suffices, the foot lifts or comes under the
        //    hip, the hip has risen by `push_off_rise_m`, or `push_off_max_s`. Then the
        //    swing leg's references are blended in again from where it is.
        // (The cheap tests first: this runs in every tick.)
        if self.push_off
            || (!self.push_off_done
                && self.phase < cfg.push_off_phase
                && self.energy_dev < -cfg.push_off_energy)
        {
            let behind = sw_rel.x < hip_rel.x - cfg.push_off_behind_m;
            let rear_low = sw_rel.y < cfg.push_off_height_m && behind;
            let [_, _, _, knee_sw] = measured;
            let v_mid = cfg.mid_speed_ratio * self.place_speed_mps;
            let short = e_now < cfg.push_off_energy_fraction * v_mid * v_mid;
            if !self.push_off
                && short
                && !self.push_off_done
                && !self.launching
                && !self.stop_requested
                && self.steps > cfg.settle_steps
                && self.profile_steady
                && self.phase < cfg.push_off_phase
                && self.energy_dev < -cfg.push_off_energy
                && rear_low
            {
                self.push_off = true;
                self.push_off_ticks = 0;
                self.push_off_hip_m = hip_rel.y;
                self.push_off_count = self.push_off_count.saturating_add(1);
            }
            if self.push_off {
                let elapsed = self.push_off_ticks as f32 * period_s;
                let (max_s, rise_m) = if e_now < cfg.push_off_stall_energy {
                    (cfg.push_off_stall_max_s, cfg.push_off_stall_rise_m)
                } else {
                    (cfg.push_off_max_s, cfg.push_off_rise_m)
                };
                if !short
                    || !behind
                    || sw_rel.y > cfg.push_off_height_m + 0.02
                    || knee_sw < cfg.push_off_min_knee_rad
                    || elapsed > max_s
                    || hip_rel.y > self.push_off_hip_m + rise_m
                {
                    self.push_off = false;
                    self.push_off_done = true;
                    // (As from a step's start: the offsets from where the outputs are,
                    // blended out over half a step; of all four, though only the swing
                    // leg's references left the gait. The torso thrown back by the
                    // push-off (0.07 rad of error, SimHal seed 8), pulled upright at once
                    // through the stance hip, pushes the hip back and takes the energy
                    // the push-off gave. Re-offset the swing leg only: SimHal's two
                    // misses near a touchdown recover (300 of 300), but through biped-sim
                    // 11 of 120 seeds fall instead of 7, seeds 2 and 3 among them; the
                    // stance knee kept as well: 5 of 120, but seed 3's launch-ramp push
                    // then takes 8 steps and SimHal recovers 294 of 300.)
                    self.step_start_pending = true;
                } else {
                    self.push_off_ticks = self.push_off_ticks.saturating_add(1);
                    // The swing hip lets the thigh turn about the planted foot (holding it
                    // against the extending knee throws the torso back).
                    let [_, r1, _, r3] = &mut reference;
                    let [_, m1, _, _] = measured;
                    *r1 = m1;
                    // The further behind the hip the foot, the more of the leg's push is
                    // forward: near under the hip a strong push lifts the body off the stance
                    // foot (which then swings back unloaded).
                    let behind_m = hip_rel.x - sw_rel.x;
                    let extend = clamp(
                        cfg.push_off_knee_rad_per_m * (behind_m - 0.05),
                        cfg.push_off_min_extend_rad,
                        cfg.push_off_knee_rad,
                    );
                    *r3 = (knee_sw - extend).max(cfg.push_off_min_knee_rad);
                    let [_, rd1, _, rd3] = &mut reference_rate;
                    *rd1 = 0.0;
                    *rd3 = 0.0;
                }
            }
        }

        // Stopping on the slowest gait the body comes to rest before mid-stance, the rear
        // foot still up: it is put down where it is (the leg's inverse kinematics to the
        // stance foot's level, a little below), and the stand takes over with both feet
        // down (see below).
        if braking
            && self.steps > 0
            && self.ticks_in_step > cfg.level_check_ticks
            && self.hip_vel.abs() <= cfg.stop_rest_speed_mps
            && sw_rel.x < -0.05
        {
            // (Only with the swing foot behind: one still swinging forward past the
            // stance foot lands ahead, with the body moving on.)
            self.settling = true;
        }
        if self.settling {
            let (l1, l2) = (pm.l1, pm.l2);
            let dx = hip_rel.x - sw_rel.x;
            let dy = hip_rel.y + cfg.settle_depth_m;
            let len2 = dx * dx + dy * dy;
            let c = clamp((len2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0);
            let knee = crate::math::atan2(crate::math::sqrt(1.0 - c * c), c);
            let (sk, ck) = T::sin_cos(knee);
            let thigh = crate::math::atan2(dx, dy) - crate::math::atan2(l2 * sk, l1 + l2 * ck);
            let [_, r1, _, r3] = &mut reference;
            *r1 = self.tilt - thigh;
            *r3 = clamp(
                knee,
                ctrl.knee_range_rad.0 + 0.05,
                ctrl.knee_range_rad.1 - 0.05,
            );
            let [_, rd1, _, rd3] = &mut reference_rate;
            *rd1 = 0.0;
            *rd3 = 0.0;
        }

        // 4. Feed-forward plus PD.
        let ff = self.feed_forward(model, &trig, s, &d, rate)?;
        let mut fb = [0.0f32; 4];
        let gains = [
            (cfg.torso_kp, cfg.torso_kd),
            (cfg.swing_hip_kp, cfg.swing_hip_kd),
            (cfg.stance_knee_kp, cfg.stance_knee_kd),
            (cfg.swing_knee_kp, cfg.swing_knee_kd),
        ];
        for ((((f, (kp, kd)), r), rd), (m, md)) in fb
            .iter_mut()
            .zip(gains)
            .zip(&reference)
            .zip(&reference_rate)
            .zip(measured.iter().zip(&measured_rate))
        {
            *f = kp * (r - m) + kd * (rd - md);
        }
        let slot = |i: usize| match i {
            i if i == idx::BETA_L => 0usize,
            i if i == idx::BETA_R => 1,
            i if i == idx::GAMMA_L => 2,
            _ => 3,
        };
        let [f_torso, f_bsw, f_gst, f_gsw] = fb;
        for ((e, r), m) in self.errors.iter_mut().zip(&reference).zip(&measured) {
            *e = r - m;
        }
        // ff is in model joint order [beta_l, beta_r, gamma_l, gamma_r].
        let mut torques = ff;
        // The torso is turned by the sum of the hip moments: the stance hip gives the
        // torso's feedback less the swing hip's. The torso comes first: the swing hip's
        // feedback is cut so that the stance hip stays within its limit (a swing hip
        // pulling at its limit would otherwise throw the torso back through the stance
        // hip's compensation).
        let hip_lim = ctrl.hip_torque_limit_nm;
        let ff_st = torques.get(slot(j_bst)).copied().unwrap_or(0.0);
        let ff_sw = torques.get(slot(j_bsw)).copied().unwrap_or(0.0);
        let f_torso = clamp_abs(f_torso, hip_lim);
        // ff_st + f_torso - f_bsw within [-lim, lim]  <=>  f_bsw within
        // [ff_st + f_torso - lim, ff_st + f_torso + lim].
        let base = ff_st + f_torso;
        let f_bsw = clamp(f_bsw, base - hip_lim, base + hip_lim);
        // ... and the swing hip's own limit.
        let f_bsw = clamp(f_bsw, -hip_lim - ff_sw, hip_lim - ff_sw);
        // After a push-off the swing leg comes back gently (see
        // `WalkConfig::push_off_swing_hip_nm`).
        let cap = cfg.push_off_swing_hip_nm;
        let f_bsw = if self.push_off_done && cap >= 0.0 {
            clamp_abs(f_bsw, cap)
        } else {
            f_bsw
        };
        if let Some(t) = torques.get_mut(slot(j_bst)) {
            *t += f_torso - f_bsw;
        }
        if let Some(t) = torques.get_mut(slot(j_bsw)) {
            *t += f_bsw;
        }
        if let Some(t) = torques.get_mut(slot(j_gst)) {
            *t += f_gst;
        }
        if let Some(t) = torques.get_mut(slot(j_gsw)) {
            *t += f_gsw;
        }
        let (mut saturated, mut non_finite) = (0u8, 0u8);
        let limits = [
            ctrl.hip_torque_limit_nm,
            ctrl.hip_torque_limit_nm,
            ctrl.knee_torque_limit_nm,
            ctrl.knee_torque_limit_nm,
        ];
        for (i, (tq, lim)) in torques.iter_mut().zip(limits).enumerate() {
            if !tq.is_finite() {
                non_finite |= 1 << i;
            }
            if !(tq.abs() <= lim) {
                saturated |= 1 << i;
            }
            *tq = clamp_abs(*tq, lim);
        }

        // 5. Touchdown from the estimated kinematics.
        self.ticks_in_step = self.ticks_in_step.saturating_add(1);
        let mut out = WalkOutput {
            torques: JointTorques::from_array(torques),
            saturated,
            non_finite,
            phase: d.s,
            touchdown: false,
            stopped: false,
        };
        let height = sw_rel.y;
        // Shortly after a touchdown both feet are still on the level ground: the rear
        // foot's apparent height over the stance foot, over their horizontal distance, is
        // the tilt's error (the whole chain turned about the stance foot).
        if self.steps > 1 && self.ticks_in_step == cfg.level_check_ticks && sw_rel.x < -0.1 {
            let e = (height - cfg.touchdown_level_m) / sw_rel.x;
            self.level_error = e;
            let e = clamp_abs(e, 0.05);
            self.tilt += cfg.touchdown_tilt_gain * e;
            // A steady error is the frozen gyro bias's: its rate over a step.
            let step_s = self.gait.step_time.max(0.2);
            self.bias += cfg.touchdown_bias_gain * e / step_s;
        }
        if height >= cfg.lift_height_m {
            self.lifted = true;
        }
        // Below the stance foot, or near it and stopped (the impact): the second rule
        // still fires when a tilt-estimate error makes the landed foot look a few mm high
        // (0.01 rad over a 0.45 m step is 4.5 mm).
        let sinking = sw_rel_vel.y;
        let landed = height <= cfg.touchdown_height_m
            || (height <= cfg.touchdown_band_m && sinking >= -cfg.touchdown_speed_m_s);
        // Stopping on the slowest gait: the body comes to rest between the feet in a
        // step it cannot finish; with both feet down and the hip nearly still, the stand
        // takes over there (at a touchdown the hip still moves at about 1 m/s).
        if self.settling
            && self.hip_vel.abs() <= cfg.stop_handover_speed_mps
            && height <= cfg.stop_rest_height_m
        {
            out.stopped = true;
        }
        // (While the rear foot is being put down no touchdown is looked for: it lands
        // behind, which is no step.)
        let touchdown_phase = if self.launching {
            cfg.launch_touchdown_phase
        } else {
            cfg.touchdown_phase
        };
        if self.lifted && d.s > touchdown_phase && landed && !self.settling {
            // Both feet on the level ground: the height left between them is the tilt's
            // error (the landed foot looks `L * error` high over a step `L` when the
            // tilt is too low), less the loaded stance foot's sink. It corrects the tilt
            // and, divided by the step's time, the frozen gyro bias.
            self.touchdown(period_s, sw_rel.x, &mut out);
        }
        Ok(out)
    }

    /// The leg swap and the per-step bookkeeping at a touchdown.
    fn touchdown(&mut self, period_s: f32, length_m: f32, out: &mut WalkOutput) {
        let time_s = self.ticks_in_step as f32 * period_s;
        let speed_mps = if time_s > 0.0 { length_m / time_s } else { 0.0 };
        self.last_step = Some(StepReport {
            length_m,
            time_s,
            speed_mps,
        });
        // A reference, not a copy: copying the config (about 340 bytes) here cost about 440
        // instructions of every touchdown tick on the M4F, the walking tick's max.
        let cfg = &self.cfg;
        // The per-step speed regulation: an integral of the step speed error on the
        // foot placement's reference. The first steps from a start are a transient.
        // Stopping: the gait's speed ramps down step by step to the slowest (no
        // regulation: the offset is let go with the ramp).
        if self.stop_requested {
            self.stop_target_mps = (self.stop_target_mps - cfg.stop_decel_mps).max(min_speed_mps());
            self.vel_offset = 0.0;
        }
        // A new command is taken at most `command_step_mps` a step (a jump of the gait
        // from 0.8 to 0.5 m/s stalls the walk).
        // (Slower than the launch gait, the ramp down waits for the start's transient:
        // from 0.5 to 0.3 m/s in the first two steps the slow body tips back.)
        // The step grows with the speed (`command_ramp_ratio` of it): a fast walk changes
        // by as large a fraction a step as a slow one. 1.2 -> 0.3 m/s takes 7 steps
        // instead of 9, 0.8 -> 1.2 three instead of four (biped-sim: within 0.05 m/s
        // after 12 and 10 steps, where neither was within the 10 s hold).
        let ramp_step = cfg
            .command_step_mps
            .max(cfg.command_ramp_ratio * self.ramp_mps);
        let down = if self.steps >= cfg.settle_steps {
            ramp_step
        } else {
            0.0
        };
        let previous_ramp_mps = self.ramp_mps;
        self.ramp_mps += clamp(self.command_mps - self.ramp_mps, -down, ramp_step);
        // Arrived at the slowest gait from a faster speed, the offset the regulation
        // carries is the faster gait's (biped-sim: +0.09 m/s at 1.2, where the slowest
        // gait needs -0.035 for its 0.42 m/s orbit to walk 0.3): integrated from there
        // it leans the body back 4-5 steps late and overshoots. Once the plant walks that
        // orbit the offset is set to the slowest gait's own and held while the lean
        // takes effect. (Set on the ramp's last steps or while the plant still walks
        // faster, or integrated on after it, the lean tipped the body back.)
        let slowest_mps = cfg.min_gait_speed_mps.max(min_speed_mps());
        if self.ramp_mps < previous_ramp_mps - 1e-4 && self.ramp_mps <= slowest_mps + 1e-4 {
            self.slow_ff_pending = cfg.slow_offset_window_steps;
        }
        let pending = self.slow_ff_pending > 0;
        self.slow_ff_pending = self.slow_ff_pending.saturating_sub(1);
        let mut hold_offset = self.slow_ff_hold > 0;
        self.slow_ff_hold = self.slow_ff_hold.saturating_sub(1);
        let excess_mps = speed_mps - slowest_mps;
        // (Stopping, the offset is let go: see above.)
        if self.stop_requested {
            self.slow_ff_pending = 0;
            self.slow_ff_hold = 0;
            hold_offset = false;
        }
        if pending
            && !self.stop_requested
            && excess_mps >= cfg.slow_offset_min_excess_mps
            && excess_mps <= cfg.slow_offset_max_excess_mps
        {
            self.slow_ff_pending = 0;
            if self.ramp_mps <= slowest_mps + 1e-4 && self.vel_offset > cfg.slow_offset_mps {
                self.vel_offset = cfg.slow_offset_mps;
                hold_offset = true;
                self.slow_ff_hold = cfg.slow_offset_hold_steps;
            }
        }
        let target = if self.stop_requested {
            self.stop_target_mps
        } else {
            self.ramp_mps
        };
        // The per-step speed regulation: the gait is interpolated at the command plus an
        // integral of the step speed error (a faster gait of the library for a walk that
        // is too slow), within `max_correction_mps` of the command (the feed-forward below
        // comes on top).
        // Not while the ramp is more than a step from the command: the plant lags the
        // ramp, and the integral wound up over a 1.2 -> 0.3 m/s ramp leans the slowing
        // body back past what it recovers from (biped-sim: a fall backward at 38.7 s).
        let ramping = (self.command_mps - self.ramp_mps).abs() > ramp_step + 1e-4;
        // The step on a faster gait after a forward push walks the push's speed: in the
        // integral it would stay for 7-10 steps.
        if self.steps >= cfg.settle_steps
            && !self.stop_requested
            && !ramping
            && !hold_offset
            && !self.boosted
        {
            self.vel_offset = clamp_abs(
                self.vel_offset + cfg.speed_gain * (target - speed_mps),
                cfg.max_correction_mps,
            );
        }
        // No wind-up beyond the gaits there are.
        let slowest = cfg.min_gait_speed_mps.max(min_speed_mps());
        // Beyond the library's ends only the foot placement acts on the offset, by at most
        // `max_beyond_mps`: no wind-up past what it can do.
        let lo = slowest - cfg.max_beyond_mps;
        let hi = fastest_gait_mps() + cfg.max_beyond_mps;
        // The offset the regulation is known to settle at for this speed goes in at once
        // (none while stopping: the ramp down lets the regulation go). Within
        // `max_correction_mps`, and within what the placement can do at this target: an
        // offset beyond `lo`/`hi` would leave the clamp below only an integral that
        // cancels it, kept through a ramp to a speed without one (a feed-forward of
        // -2 m/s at 0.8 left +1.4 m/s in the integral, and the placement at `hi` after
        // a command change). The default's (at most 0.05 m/s) is inside both. Where the
        // two bounds conflict (a slowest gait above the command) the placement's range
        // wins; a NaN or negative `max_correction_mps` is a bound of 0, and a result
        // that is not finite (a NaN `lo` or `hi`) no feed-forward.
        let ff = if self.stop_requested {
            0.0
        } else {
            let bound = if cfg.max_correction_mps > 0.0 {
                cfg.max_correction_mps
            } else {
                0.0
            };
            let ff = clamp(
                clamp_abs(speed_feed_forward(&cfg.speed_feed_forward, target), bound),
                lo - target,
                hi - target,
            );
            if ff.is_finite() {
                ff
            } else {
                0.0
            }
        };
        self.vel_offset = clamp(self.vel_offset, lo - target - ff, hi - target - ff);
        self.place_speed_mps = target + ff + self.vel_offset;
        let previous_gait_mps = self.gait_speed_mps;
        self.gait_speed_mps = clamp(self.place_speed_mps, slowest, fastest_gait_mps());
        // The last step's energy profile is the reference for a push-off unless the walk
        // is slowing by design: a slower gait (the command's ramp down), or a step that
        // was faster than the speed now aimed at (the body still catching up with a ramp
        // down; after a forward push). A faster gait has more energy, which only makes a
        // push's deficit look larger. Nor after a step on a faster gait after a forward push
        // (its energy is the push's).
        self.profile_steady = self.gait_speed_mps - previous_gait_mps
            >= -cfg.push_off_max_gait_change_mps
            && speed_mps <= self.place_speed_mps + cfg.push_off_max_overspeed_mps
            && !self.boosted;
        // A forward push since the foot placement was set: the next step on a faster gait.
        // The reference is the speed of the last touchdown on the same gait that was
        // itself no push's (see `WalkConfig::forward_push_speed_mps`; NaN while there is
        // none), and not in the start's transient (the body speeds up on the launch gait).
        let band = cfg.forward_push_speed_mps;
        // On the launch's ramp every step changes the gait: the last touchdown is the
        // reference, raised by the gait's rise (not lowered by a fall: the plant lags a
        // slowing ramp, and that lag is no push).
        let launch_ramp = self.from_stand
            && self.steps > cfg.settle_steps
            && self.steps <= cfg.forward_push_launch_steps;
        let launch_excess = self.hip_vel
            - (self.launch_td_vel + (previous_gait_mps - self.launch_td_gait_mps).max(0.0));
        let excess = self.hip_vel - self.td_vel_ref;
        let steady_gait = self.td_vel_ref.is_finite()
            && (self.td_vel_gait_mps - previous_gait_mps).abs()
                <= cfg.forward_push_max_gait_change_mps;
        let settling = self.steps <= cfg.settle_steps.saturating_add(1);
        // (A NaN launch reference compares false: no step on a faster gait.)
        let launch_push =
            launch_ramp && !self.stop_requested && !self.boosted && launch_excess > band;
        let forward_push = !self.launching
            && !self.stop_requested
            && !self.boosted
            && !settling
            && steady_gait
            && excess > band;
        let forward_push = forward_push || launch_push;
        let excess = if launch_push { launch_excess } else { excess };
        if self.from_stand && self.steps <= cfg.forward_push_launch_steps {
            // A pushed touchdown, found by either test, is no reference.
            self.launch_td_vel = if forward_push { f32::NAN } else { self.hip_vel };
            self.launch_td_gait_mps = previous_gait_mps;
        }
        if !self.boosted && !launch_push {
            let near_aim = (speed_mps - target).abs() <= band;
            let reference = if settling {
                true
            } else if steady_gait {
                excess.abs() <= band
            } else {
                near_aim
            };
            if reference {
                self.td_vel_ref = self.hip_vel;
                self.td_vel_gait_mps = previous_gait_mps;
            } else if !steady_gait {
                self.td_vel_ref = f32::NAN;
            }
        }
        let raw = cfg.forward_push_gain * excess;
        // (`min` would pass a NaN side's other: spelt out so that NaN is no step.)
        let faster = if raw > 0.0 && cfg.forward_push_max_mps >= 0.0 {
            raw.min(cfg.forward_push_max_mps)
        } else {
            0.0
        };
        let gait_mps = if forward_push && faster > 0.0 {
            clamp(self.gait_speed_mps + faster, slowest, fastest_gait_mps())
        } else {
            self.gait_speed_mps
        };
        // (At the fastest gait already, or for a NaN or non-positive `faster`: no step on
        // a faster gait, nothing to keep out of the integral.)
        let boost = gait_mps > self.gait_speed_mps;
        if boost {
            self.forward_push_count = self.forward_push_count.saturating_add(1);
        }
        self.boosted = boost;
        self.gait = gait_for_speed(gait_mps);
        self.stance = self.stance.other();
        self.ticks_in_step = 0;
        self.steps = self.steps.saturating_add(1);
        self.phase = 0.0;
        self.step_start_pending = true;
        self.launching = false;
        self.lifted = false;
        self.energy_sum = 0.0;
        self.energy_n = 0;
        // This step's energy profile is the next one's reference.
        self.energy_prev = self.energy_cur;
        self.energy_cur = [f32::NAN; ENERGY_BINS];
        self.energy_dev = 0.0;
        self.push_off = false;
        self.push_off_done = false;
        // The new stance leg's phase rate: the old swing leg's, at the same torso.
        self.rate = self.rate.max(0.0);
        out.touchdown = true;
        if self.stop_requested && self.stop_ramp_done() {
            self.brake_steps = self.brake_steps.saturating_add(1);
        }
        // At a touchdown only as the last resort: the body moves at about 1 m/s there on
        // the slow gaits, too fast for the stand (it is stopped at rest, see `tick`).
        out.stopped = self.stop_requested && self.brake_steps >= cfg.stop_brake_steps;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_hits_the_table_and_lies_between_neighbours() {
        for g in &GAITS {
            let i = gait_for_speed(g.speed);
            assert!((i.theta_plus - g.theta_plus).abs() < 1e-6);
            assert_eq!(i.coeffs, g.coeffs);
        }
        let (a, b) = (GAITS[3], GAITS[4]);
        let mid = gait_for_speed(0.5 * (a.speed + b.speed));
        assert!((mid.step_length - 0.5 * (a.step_length + b.step_length)).abs() < 1e-5);
        // Out of range and NaN clamp to the ends.
        assert_eq!(gait_for_speed(5.0), GAITS[GAITS.len() - 1]);
        assert_eq!(gait_for_speed(f32::NAN), GAITS[0]);
    }

    #[test]
    fn joint_moments_match_the_models_inverse_dynamics() {
        let model =
            Model::<biped_model::trig::Minimax>::with_trig(biped_model::Params::RABBIT).unwrap();
        let gait = gait_for_speed(0.8);
        let mut s = post_impact_state(&model, &gait, 0.003).unwrap();
        s.qd = [0.3, -0.1, 0.7, -1.2, 2.1, 0.4, -3.0];
        let qdd = [1.0, -2.0, 0.5, 3.0, -4.0, 2.5, -1.5];
        for stance in [Leg::Left, Leg::Right] {
            let f = Vec2::new(40.0, 300.0);
            let forces = match stance {
                Leg::Left => FootForces {
                    left: f,
                    right: Vec2::ZERO,
                },
                Leg::Right => FootForces {
                    left: Vec2::ZERO,
                    right: f,
                },
            };
            let want = model.inverse_dynamics(&s, &qdd, &forces).unwrap().torques;
            let t = model.trig_terms(&s.q);
            let aqdd = model.mass_matrix(&t).mul_vec(&qdd);
            let b0 = model.rhs(&t, &s.qd, &JointTorques::ZERO, &FootForces::default());
            let (jx, jy, _) = foot_jacobian(&model, &t, &s, stance);
            let got = joint_moments(&aqdd, &b0, &jx, &jy, f);
            for (g, w) in got.iter().zip(want.to_array()) {
                assert!(
                    (g - w).abs() < 1e-3 * (1.0 + w.abs()),
                    "{got:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn pinned_feed_forward_is_the_models_inverse_dynamics_with_the_foot_pinned() {
        let model =
            Model::<biped_model::trig::Minimax>::with_trig(biped_model::Params::RABBIT).unwrap();
        for (speed, phase, rate) in [(0.8, 0.1, 2.0), (0.3, 0.5, 0.7), (1.2, 0.9, 3.1)] {
            let gait = gait_for_speed(speed);
            let s = post_impact_state(&model, &gait, 0.003).unwrap();
            let d = gait.desired_at(phase);
            for stance in [Leg::Left, Leg::Right] {
                let t = model.trig_terms(&s.q);
                let p = pinned_feed_forward(&model, &t, &s, &d, rate, stance).unwrap();
                let f = match stance {
                    Leg::Left => FootForces {
                        left: p.force,
                        right: Vec2::ZERO,
                    },
                    Leg::Right => FootForces {
                        left: Vec2::ZERO,
                        right: p.force,
                    },
                };
                // The base rows balance and the joint rows give the moments.
                let id = model.inverse_dynamics(&p.nominal, &p.qdd, &f).unwrap();
                for r in id.base_residual {
                    assert!(r.abs() < 1e-3 * (1.0 + p.force.y.abs()), "{id:?}");
                }
                for (g, w) in p.torques.iter().zip(id.torques.to_array()) {
                    assert!((g - w).abs() < 1e-3 * (1.0 + w.abs()), "{p:?} vs {id:?}");
                }
                // The foot stays pinned: J q'' + J' q' = 0.
                let (jx, jy, jdqd) = foot_jacobian(&model, &t, &p.nominal, stance);
                let dot = |j: &[f32; DOF]| j.iter().zip(&p.qdd).map(|(a, b)| a * b).sum::<f32>();
                assert!((dot(&jx) + jdqd.x).abs() < 1e-3, "{p:?}");
                assert!((dot(&jy) + jdqd.y).abs() < 1e-3, "{p:?}");
                // The outputs follow the gait: q''_j = ddh_j rate^2 + dh_j theta''.
                let ua = (get_alpha(&p.qdd) - d.ddh[0] * rate * rate
                    + 0.5 * d.ddh[2] * rate * rate)
                    / (1.0 + d.dh[0] - 0.5 * d.dh[2]);
                for ((&j, ddh), dh) in stance.joints().iter().zip(&d.ddh).zip(&d.dh) {
                    let want = ddh * rate * rate + dh * ua;
                    assert!((p.qdd[j] - want).abs() < 1e-3 * (1.0 + want.abs()));
                }
                // The nominal rates are the gait's.
                for (&j, dh) in stance.joints().iter().zip(&d.dh) {
                    assert_eq!(p.nominal.qd[j], dh * rate);
                }
            }
        }
    }

    #[test]
    fn tick_with_the_estimators_terms_is_tick() {
        let model =
            Model::<biped_model::trig::Minimax>::with_trig(biped_model::Params::RABBIT).unwrap();
        let ctrl = crate::config::Config::DEFAULT.controller;
        let gait = gait_for_speed(0.8);
        let mut s = post_impact_state(&model, &gait, 0.003).unwrap();
        let mut a = Walker::new(WalkConfig::DEFAULT, Leg::Left, 0.8);
        let mut b = a;
        for i in 0..300 {
            // Move the joints and the torso along, as a walk would.
            for (q, qd) in s.q.iter_mut().zip(&s.qd) {
                *q += qd * 1e-3;
            }
            s.qd[idx::ALPHA] += 0.01 * (i as f32 * 0.1).sin();
            let est = Estimate {
                state: s,
                kinematics: model.kinematics(&s).unwrap(),
                contact: [true, false],
                gyro_bias: 0.01,
                ..Estimate::default()
            };
            let t = model.trig_terms(&est.state.q);
            let oa = a.tick(&model, &ctrl, &est, 1e-3);
            let ob = b.tick_with(&model, &ctrl, &est, &t, 1e-3);
            assert_eq!(oa, ob);
            // (By their printed state: the energy profiles hold NaN where a bin has no
            // sample yet, which `==` never finds equal.)
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
            let bits = |o: &Result<WalkOutput, ModelError>| {
                o.map(|o| o.torques.to_array().map(f32::to_bits))
            };
            assert_eq!(bits(&oa), bits(&ob));
        }
        assert!(a.tilt() != 0.0);
    }

    /// After a push-off the swing hip's cap: a NaN or negative one is no cap (the torques
    /// those of a walker without one, finite), a real one changes them.
    #[test]
    fn a_nan_or_negative_swing_hip_cap_is_no_cap() {
        let model =
            Model::<biped_model::trig::Minimax>::with_trig(biped_model::Params::RABBIT).unwrap();
        let ctrl = crate::config::Config::DEFAULT.controller;
        let gait = gait_for_speed(0.8);
        let s = post_impact_state(&model, &gait, 0.003).unwrap();
        let est = Estimate {
            state: s,
            kinematics: model.kinematics(&s).unwrap(),
            contact: [true, false],
            ..Estimate::default()
        };
        let torques = |cap: f32| {
            let cfg = WalkConfig {
                push_off_swing_hip_nm: cap,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, 0.8);
            w.push_off_done = true;
            (0..20)
                .map(|_| {
                    w.tick(&model, &ctrl, &est, 1e-3)
                        .unwrap()
                        .torques
                        .to_array()
                })
                .collect::<Vec<_>>()
        };
        let uncapped = torques(f32::INFINITY);
        assert!(uncapped.iter().flatten().all(|t| t.is_finite()));
        for cap in [f32::NAN, -5.0, f32::NEG_INFINITY] {
            assert_eq!(torques(cap), uncapped, "cap {cap}");
        }
        assert_ne!(
            torques(0.0),
            uncapped,
            "a cap of 0 holds the swing hip's feedback"
        );
    }

    #[test]
    fn the_speed_feed_forward_interpolates_its_knots_and_is_never_nan() {
        let k = WalkConfig::DEFAULT.speed_feed_forward;
        assert_eq!(speed_feed_forward(&k, 0.3), 0.0);
        assert_eq!(speed_feed_forward(&k, 0.8), -0.05);
        assert!((speed_feed_forward(&k, 0.6) + 0.025).abs() < 1e-6);
        assert!((speed_feed_forward(&k, 0.95) + 0.025).abs() < 1e-6);
        assert_eq!(speed_feed_forward(&k, 1.2), 0.0);
        assert_eq!(speed_feed_forward(&k, f32::NAN), 0.0);
        // Hostile knots: NaN, infinite, out of order, negative speeds.
        for knots in [
            [[f32::NAN; 2]; 4],
            [
                [0.5, f32::NAN],
                [0.7, f32::INFINITY],
                [0.9, -0.05],
                [1.0, 0.0],
            ],
            [[1.0, 0.1], [0.5, -0.1], [0.9, 0.2], [0.2, 0.3]],
            [
                [-1.0, -0.1],
                [-0.5, f32::NEG_INFINITY],
                [0.0, 0.0],
                [-2.0, 0.0],
            ],
            [[0.8, 0.1], [0.8, 0.2], [0.8, f32::NAN], [0.8, 0.0]],
        ] {
            for v in [
                -1.0f32,
                0.0,
                0.3,
                0.6,
                0.8,
                0.95,
                1.4,
                f32::NAN,
                f32::INFINITY,
            ] {
                assert!(
                    speed_feed_forward(&knots, v).is_finite(),
                    "{knots:?} at {v}"
                );
            }
        }
        // A walker with NaN knots regulates as one without a feed-forward.
        let run = |knots: [[f32; 2]; 4]| {
            let cfg = WalkConfig {
                speed_feed_forward: knots,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, 0.8);
            w.launching = false;
            steady(&mut w, 6);
            (w.place_speed_mps, w.gait_speed_mps)
        };
        let none = run([[0.5, 0.0]; 4]);
        assert_eq!(run([[f32::NAN; 2]; 4]), none);
        assert_eq!(
            run([[0.5, f32::NAN], [0.7, f32::NAN], [0.9, 0.0], [1.0, 0.0]]),
            none
        );
        // The default's: 0.05 m/s slower where the integral has the same offset.
        let (place, gait) = run(WalkConfig::DEFAULT.speed_feed_forward);
        assert!(
            (place - (none.0 - 0.05)).abs() < 1e-5,
            "{place} vs {none:?}"
        );
        assert!((gait - (none.1 - 0.05)).abs() < 1e-5, "{gait} vs {none:?}");
    }

    /// The forced stop (the last resort of a stop that does not come to rest) comes a
    /// fixed number of steps into the slowest gait, after the ramp down from any gait:
    /// from the library's fastest at the default ramp and at slower ramps (with a count
    /// from the request, 12 steps, a ramp of 0.05 m/s a step from 1.4 m/s was cut off at
    /// 0.76 m/s).
    #[test]
    fn a_stop_is_forced_only_on_the_slowest_gait_after_the_ramp() {
        for decel in [0.1f32, 0.05, 0.02] {
            let cfg = WalkConfig {
                stop_decel_mps: decel,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, max_speed_mps());
            // The speed regulation may walk the fastest gait.
            w.gait_speed_mps = fastest_gait_mps();
            w.request_stop();
            let slowest = min_speed_mps() + 0.5 * decel;
            let mut reached = None;
            let mut forced = None;
            for n in 1..=500u32 {
                // Fast steps: the body never comes to rest.
                w.ticks_in_step = 500;
                let mut out = WalkOutput::default();
                w.touchdown(1e-3, 0.6, &mut out);
                if reached.is_none() && w.stop_target_mps <= slowest {
                    reached = Some(n);
                }
                if out.stopped {
                    forced = Some(n);
                    break;
                }
            }
            let (reached, forced) = (reached.expect("ramp ends"), forced.expect("forced"));
            // The ramp's length from the grid point below the fastest gait.
            let ramp =
                ((fastest_gait_mps() - min_speed_mps() - STOP_GRID_OFFSET_MPS) / decel) as u32;
            assert!(
                reached.abs_diff(ramp) <= 1,
                "{decel}: ramp {reached} vs {ramp}"
            );
            assert_eq!(forced, reached + cfg.stop_brake_steps - 1, "{decel}");
        }
    }

    #[test]
    fn a_stop_without_a_ramp_is_still_forced() {
        for decel in [0.0f32, -0.1, f32::NAN, f32::NEG_INFINITY] {
            let cfg = WalkConfig {
                stop_decel_mps: decel,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, max_speed_mps());
            w.request_stop();
            let forced = (1..=50u32).find(|_| {
                w.ticks_in_step = 500;
                let mut out = WalkOutput::default();
                w.touchdown(1e-3, 0.6, &mut out);
                out.stopped
            });
            assert_eq!(forced, Some(cfg.stop_brake_steps), "{decel}");
        }
    }

    /// A touchdown after a step of `time_s` and `length_m` with the hip at `hip_vel`
    /// (m/s) over the old stance foot.
    fn step_on(w: &mut Walker, time_s: f32, length_m: f32, hip_vel: f32) {
        w.ticks_in_step = (time_s * 1e3) as u32;
        w.hip_vel = hip_vel;
        let mut out = WalkOutput::default();
        w.touchdown(1e-3, length_m, &mut out);
    }

    /// Steady steps at 0.8 m/s (0.6 s, 0.48 m), the hip at 0.8 m/s at every touchdown.
    fn steady(w: &mut Walker, n: u32) {
        for _ in 0..n {
            step_on(w, 0.6, 0.48, 0.8);
        }
    }

    /// A walker as `Walker::from_stand` leaves it (0.5 m/s launch gait, ramp to 0.8).
    fn launched() -> Walker {
        let mut w = Walker::new(WalkConfig::DEFAULT, Leg::Left, 0.5);
        w.command_mps = 0.8;
        w.ramp_mps = 0.5;
        w.launching = true;
        w.from_stand = true;
        w
    }

    #[test]
    fn a_forward_push_on_the_launch_ramp_walks_the_next_step_on_a_faster_gait() {
        // Unpushed: the ramp's touchdowns speed up with the gait, no faster step.
        let mut w = launched();
        for v in [0.45, 0.55, 0.62, 0.68, 0.72, 0.76, 0.8] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
        // Pushed before the fourth touchdown (the gait changed at every step before it).
        let mut w = launched();
        for v in [0.45, 0.55, 0.62] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        let regulated = w.gait_speed_mps;
        step_on(&mut w, 0.5, 0.4, 0.95);
        assert_eq!(w.forward_push_steps(), 1);
        assert!(gait_speed_of(&w) > regulated + 0.15);
        // A NaN hip speed (or none of it from a stand, 0) is no faster step.
        let mut w = launched();
        for v in [0.45, 0.55, f32::NAN, 0.62] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
        let mut w = launched();
        w.cfg.forward_push_launch_steps = 0;
        for v in [0.45, 0.55, 0.62, 0.95] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
        // The reference rises with the gait: a hip faster than the last touchdown's by
        // the gait's rise plus less than the band is no push (it would be with the rise
        // left out, or with its sign turned).
        let mut w = launched();
        for v in [0.45, 0.55] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        let before = w.gait_speed_mps;
        step_on(&mut w, 0.55, 0.4, 0.62);
        let rise = w.gait_speed_mps - before;
        // (Dropping the rise would read `rise + 0.05` as the excess: over the band.)
        assert!(
            rise + 0.05 > w.cfg.forward_push_speed_mps,
            "the ramp rises: {rise}"
        );
        step_on(&mut w, 0.55, 0.4, 0.62 + rise + 0.05);
        assert_eq!(w.forward_push_steps(), 0);
        // Not on a walk launched mid-stride (`Walker::new`): only from a stand.
        let mut w = launched();
        w.from_stand = false;
        for v in [0.45, 0.55, 0.62, 0.95] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
        // A window past every step (u32::MAX) neither overflows nor fires unpushed.
        let mut w = launched();
        w.cfg.forward_push_launch_steps = u32::MAX;
        for v in [0.45, 0.55, 0.62, 0.68, 0.72, 0.76, 0.8, 0.8, 0.8] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
    }

    #[test]
    fn a_slowing_launch_ramp_lowers_no_forward_push_reference() {
        // A start to 0.3 m/s: the gait falls from the launch's 0.5 while the plant lags.
        // A hip faster than the last touchdown's by less than the band is no push, though
        // it is faster by more than the band than that speed lowered by the gait's fall.
        let mut w = launched();
        w.command_mps = 0.3;
        for v in [0.45, 0.5] {
            step_on(&mut w, 0.55, 0.4, v);
        }
        let before = w.gait_speed_mps;
        step_on(&mut w, 0.55, 0.4, 0.5);
        let drop = before - w.gait_speed_mps;
        assert!(drop > 0.03, "the ramp falls: {drop}");
        let band = w.cfg.forward_push_speed_mps;
        step_on(&mut w, 0.55, 0.4, 0.5 + band - 0.5 * drop);
        assert_eq!(w.forward_push_steps(), 0);
    }

    #[test]
    fn a_late_forward_push_walks_the_next_step_on_a_faster_gait() {
        let mut w = Walker::new(WalkConfig::DEFAULT, Leg::Left, 0.8);
        w.launching = false;
        steady(&mut w, 12);
        assert_eq!(w.forward_push_steps(), 0);
        let regulated = w.gait_speed_mps;
        // The hip 0.3 m/s fast at the touchdown, the step itself on speed.
        step_on(&mut w, 0.6, 0.48, 1.1);
        assert_eq!(w.forward_push_steps(), 1);
        let boosted = gait_speed_of(&w);
        assert!(boosted > regulated + 0.25, "{boosted} vs {regulated}");
    }

    #[test]
    fn the_body_catching_up_after_a_backward_push_is_no_forward_push() {
        let mut w = Walker::new(WalkConfig::DEFAULT, Leg::Left, 0.8);
        w.launching = false;
        steady(&mut w, 12);
        // A backward push: a slow, long step and a slow touchdown; the regulation's
        // integral moves the gait by more than `forward_push_max_gait_change_mps`.
        step_on(&mut w, 0.9, 0.45, 0.45);
        // The body speeds back up, step by step, on gaits that change little.
        for v in [0.6f32, 0.75, 0.8, 0.8, 0.8] {
            step_on(&mut w, 0.6, 0.6 * v, v);
        }
        assert_eq!(w.forward_push_steps(), 0);
    }

    #[test]
    fn hostile_forward_push_settings_neither_panic_nor_slow_the_gait() {
        for (gain, max) in [
            (f32::NAN, 0.4),
            (f32::NAN, f32::NAN),
            (1.0, f32::NAN),
            (-1.0, 0.4),
            (f32::INFINITY, 0.4),
        ] {
            let cfg = WalkConfig {
                forward_push_gain: gain,
                forward_push_max_mps: max,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, 0.8);
            w.launching = false;
            steady(&mut w, 12);
            let regulated = w.gait_speed_mps;
            step_on(&mut w, 0.6, 0.48, 1.1);
            let next = gait_speed_of(&w);
            assert!(
                next.is_finite() && next >= regulated,
                "{gain} {max}: {next}"
            );
            assert!(next <= regulated + 0.4 + 1e-6 || max.is_nan() && next <= fastest_gait_mps());
        }
        // `settle_steps` at its largest: no overflow at a touchdown.
        let cfg = WalkConfig {
            settle_steps: u32::MAX,
            ..WalkConfig::DEFAULT
        };
        let mut w = Walker::new(cfg, Leg::Left, 0.8);
        steady(&mut w, 3);
    }

    /// The gait speed the step just begun walks (m/s), from the gait it was given.
    fn gait_speed_of(w: &Walker) -> f32 {
        w.gait.speed
    }

    fn get_alpha(q: &[f32; DOF]) -> f32 {
        q[idx::ALPHA]
    }

    /// The feed-forward is held within `max_correction_mps` and the placement's range:
    /// it never forces the integral to cancel it, and the placement stays within the
    /// library's fastest gait plus `max_beyond_mps`.
    #[test]
    fn the_speed_feed_forward_is_bounded_and_leaves_the_integral_alone() {
        let max_corr = WalkConfig::DEFAULT.max_correction_mps;
        let hi = fastest_gait_mps() + WalkConfig::DEFAULT.max_beyond_mps;
        // +0.5 m/s everywhere, commanded at the top, slow steps: the feed-forward is held
        // at the placement's room (0.3 m/s), and the integral winds up from 0 (unbounded,
        // the feed-forward would have forced it to -0.2).
        let cfg = WalkConfig {
            speed_feed_forward: [[0.5, 0.5]; 4],
            ..WalkConfig::DEFAULT
        };
        let mut w = Walker::new(cfg, Leg::Left, max_speed_mps());
        w.launching = false;
        for n in 0..40 {
            step_on(&mut w, 0.6, 0.48, 0.8);
            assert!(w.place_speed_mps <= hi + 1e-6, "{}", w.place_speed_mps);
            assert!(w.velocity_offset_mps().abs() <= max_corr + 1e-6);
            assert!(
                w.velocity_offset_mps() >= -1e-6,
                "step {n}: {}",
                w.velocity_offset_mps()
            );
            let ff = w.place_speed_mps - w.ramp_mps - w.velocity_offset_mps();
            assert!(ff <= max_corr + 1e-5, "step {n}: ff {ff}");
        }
        // A NaN or negative bound is a bound of 0: no feed-forward, finite placements.
        for bad in [f32::NAN, -0.3] {
            let cfg = WalkConfig {
                speed_feed_forward: [[0.5, 0.5]; 4],
                max_correction_mps: bad,
                ..WalkConfig::DEFAULT
            };
            let mut w = Walker::new(cfg, Leg::Left, 0.8);
            w.launching = false;
            steady(&mut w, 12);
            assert!(
                w.place_speed_mps.is_finite(),
                "{bad}: {}",
                w.place_speed_mps
            );
            let ff = w.place_speed_mps - w.ramp_mps - w.velocity_offset_mps();
            assert!(ff.abs() < 1e-6, "{bad}: ff {ff}");
        }
        // -2 m/s up to 0.9 m/s, none from 1.0: at 0.8 the feed-forward is held at
        // `max_correction_mps` (on speed, the integral stays at 0), and after a command
        // change to 1.2 the placement follows the ramp, not `hi`.
        let cfg = WalkConfig {
            speed_feed_forward: [[0.5, -2.0], [0.9, -2.0], [1.0, 0.0], [1.2, 0.0]],
            ..WalkConfig::DEFAULT
        };
        let mut w = Walker::new(cfg, Leg::Left, 0.8);
        w.launching = false;
        steady(&mut w, 12);
        assert!(
            (w.place_speed_mps - (0.8 - max_corr)).abs() < 1e-5,
            "{} {}",
            w.place_speed_mps,
            w.velocity_offset_mps()
        );
        w.set_command(1.2);
        for n in 0..12 {
            steady(&mut w, 1);
            let ff = w.place_speed_mps - w.ramp_mps - w.velocity_offset_mps();
            assert!(ff.abs() <= max_corr + 1e-5, "step {n}: ff {ff}");
            assert!(
                w.velocity_offset_mps().abs() <= max_corr + 1e-6,
                "step {n}: {}",
                w.velocity_offset_mps()
            );
            if w.ramp_mps >= 1.0 {
                assert!(
                    w.place_speed_mps <= w.ramp_mps + max_corr + 1e-5,
                    "step {n}: place {} at ramp {}",
                    w.place_speed_mps,
                    w.ramp_mps
                );
            }
        }
    }

    /// Stopping, the placement aims at the stop's ramp alone: no feed-forward, no
    /// integral.
    #[test]
    fn a_stop_has_no_speed_feed_forward() {
        let mut w = Walker::new(WalkConfig::DEFAULT, Leg::Left, 0.8);
        w.launching = false;
        steady(&mut w, 12);
        w.request_stop();
        steady(&mut w, 1);
        assert!(w.stop_target_mps > 0.5 && w.stop_target_mps < 0.9);
        assert_eq!(w.place_speed_mps, w.stop_target_mps);
    }

    /// Knot pairs of no span are skipped (the pair after them is used), and a table out
    /// of order gives its first knot's offset for every speed up to that knot's.
    #[test]
    fn the_speed_feed_forward_skips_bad_knots_by_value() {
        let k = [[0.5, 0.0], [0.7, -0.05], [0.7, -0.1], [1.0, 0.0]];
        assert!((speed_feed_forward(&k, 0.8) - lerp(-0.1, 0.0, 1.0 / 3.0)).abs() < 1e-6);
        assert!((speed_feed_forward(&k, 0.7) + 0.05).abs() < 1e-6);
        assert!((speed_feed_forward(&k, 0.6) + 0.025).abs() < 1e-6);
        let k = [[1.0, 0.1], [0.5, -0.1], [0.9, 0.2], [0.2, 0.3]];
        for v in [-1.0f32, 0.0, 0.2, 0.3, 0.5, 0.7, 0.9, 1.0] {
            assert_eq!(speed_feed_forward(&k, v), 0.1, "{v}");
        }
    }
}
