"""Where every value of a study config comes from (issue 24): one table a study, a row a
dotted-key pattern with its kind, its source and the rule that fixed it.

First matching row wins. ``thesis`` rows cite the equation or section (their rule is
the thesis); every other row states its rule: what fixed the value before the study and
why it cannot decide a verdict (the kinds: :mod:`lbg_net.study.preregistration`).
``simulation`` rows are the simulated people, robot, material and world: what a rig's
people and world supply and the method never reads; they are the same in every arm.
"""

from __future__ import annotations

from typing import NamedTuple

THESIS = "thesis"


class Row(NamedTuple):
    pattern: str
    kind: str
    source: str
    rule: str = ""


#: a value of the task itself, the same in every arm and in the training
TASK = "the task's geometry, identical in every arm and in the training; changing it is a new study"
#: a simulated person's parameter: drawn per person from the study's seeds, the same person in every arm
PEOPLE = ("a model of the simulated people (intent, skill spread, arm impedance), the same person in every "
          "arm; on a rig the people supply it")
#: an EM budget that does not stop the fit
EM_CAP = "an iteration cap above convergence: EM stops at its tolerance (converged_ recorded with each model)"
#: the study's arms and sizes
ARMS = "the study's design: which arms run, fixed before the first trial, recorded"
#: a named alternative of the method whose default is the thesis's method
NAMED = "a named option (docs); the default is the thesis's method or the device's units"

#: a pretest cohort's size
COHORT = "the pretest cohort's size: other people than every arm and the training (asserted)"
#: a trial's time limit
TIMEOUT = "a time-out far above every trial's completion time (a trial that hits it is reported)"
#: the catch-all row's rule, refused for a shipped config (tests/study/test_preregistration.py)
UNCLASSIFIED = "unclassified: a new key states its rule in lbg_net/study/preregistration_tables.py"

TABLES: dict[str, tuple[Row, ...]] = {
    "ch2": (
        Row("passivity", THESIS, "ch. 2: the stylus guidance is a spring, eq. 9/16, rendered without a tank "
                                 "('none'); 'tank': STYLUS_TANK, sized by hand after results (docs/passivity.md)"),
        Row("tank", "option", "STYLUS_TANK, sized by hand after results (docs/passivity.md), or 'device' (rule)",
            "used by the tank arm only (passivity: none renders no tank); 'device': rule.stylus.tank_j"),
        Row("tank.*", "option", "STYLUS_TANK, sized by hand after results (docs/passivity.md)",
            "used by the tank arm only; sized by hand after results (docs/passivity.md)"),
        Row("constant_stiffness", THESIS, "ch. 2 CS-HG: K = 118 N/m, best of 44, 118, 166, 222 (EQUATIONS.md)"),
        Row("damping", THESIS, "eq. 9/16: f = -K_V (x - x_d), a spring only"),
        Row("modes", THESIS, "ch. 2.5: NHG, CS-HG, HMM-HG, HCRF-HG"),
        Row("tasks", THESIS, "ch. 2.5.3: square (Low) and peg (Medium) tasks"),
        Row("subjects", "design", "ch. 2.5: 18 subjects in the thesis; fewer in the CI-sized configs",
            "the thesis's 18, or a CI size (recorded)"),
        Row("trials", "design", "trials per subject, task and mode", "one trial per mode as the thesis"),
        Row("seed", "design", "identity and noise seeds of the simulated people (any value; recorded)",
            "any value, recorded; the people's seeds are disjoint from the training's (asserted)"),
        Row("training.seed", "design", "seeds of the training people (disjoint from the study's, asserted)",
            "any value, recorded; disjoint from the study's people (asserted)"),
        Row("training.n_states", THESIS, "ch. 2: HMM 15 states"),
        Row("training.n_mix", THESIS, "ch. 2: 2 mixtures"),
        Row("training.hcrf_hidden", THESIS, "ch. 2: HCRF 15 hidden states"),
        Row("training.hcrf_gestures", THESIS, "ch. 2: HCRF over 6 gestures"),
        Row("training.hmm_gestures", THESIS, "ch. 2: the square task's 4 gestures"),
        Row("training.window", THESIS, "eq. 7: O = the last n = 5 observations"),
        Row("training.filter_window", THESIS, "ch. 2, 3: 3-point moving average of the gain"),
        Row("training.k_min", THESIS, "eq. 10: K in [0, 222] N/m"),
        Row("training.k_max", THESIS, "eq. 10: K in [0, 222] N/m; Phantom stable below 1015 N/m"),
        Row("training.thesis_s_min", THESIS, "eq. 10: GS in [-400, 0]"),
        Row("training.thesis_s_max", THESIS, "eq. 10: GS in [-400, 0]"),
        Row("training.users", THESIS, "ch. 2.4: 'a data set was gathered from nine users'"),
        Row("training.repetitions", THESIS, "ch. 2.4: 'performed each basic gesture ten times'"),
        Row("training.calibration", "option", "docs/chapter2.md: 'thesis' uses the printed GS range; 'pretest' the "
                                              "thesis's recipe (GS_min = the balanced window-recognition-error "
                                              "threshold of the pretest cohort, lbg_net/training/pretest.py)",
            "the thesis's recipe ('pretest', ch. 2.3: GS_min 'selected based on ... a pretest user study')"),
        Row("training.s_min_percentile", "pretest_cohort",
            "docs/chapter2.md: with calibration 'percentile', GS_min = this percentile of the pretest novices' scores",
            "used by calibration 'percentile' only, on the pretest cohort"),
        Row("training.pretest_experts", "pretest_cohort",
            "docs/chapter2.md: the pretest cohort's experts (calibration 'pretest'; other people, asserted)",
            COHORT),
        Row("training.pretest_novices", "pretest_cohort", "docs/chapter2.md: the pretest cohort's size (other people)",
            COHORT),
        Row("training.heldout_users", "pretest_cohort", "docs/chapter2.md: held-out experts calibrating GS_max",
            "held-out experts, other people than the training users (asserted)"),
        Row("training.target_gain", THESIS, "ch. 2 CS-HG's 118 N/m: the HCRF range's target (docs/chapter2.md)"),
        Row("training.user_skill_*", "simulation", "docs/chapter2.md: the training users' skill (experts: 'at "
                                                   "least 10 hours' of practice, ch. 2.4)", PEOPLE),
        Row("training.n_iter", "option", "docs/models.md: EM iterations of the gesture HMMs",
            "an EM budget set by hand (hmmlearn's default is 10)"),
        Row("training.min_covar", "option", "docs/models.md: the covariance floor (relative to each feature's "
                                            "variance)", "set by hand: a floor far below every feature's variance"),
        Row("training.hcrf_sigma2", "option", "docs/models.md: the HCRF's Gaussian prior variance (the thesis "
                                              "gives none)", "set by hand: a weak L2 prior (the thesis gives none)"),
        Row("training.hcrf_max_iter", "option", "docs/models.md: L-BFGS iterations of the HCRF",
            "an L-BFGS budget set by hand"),
        Row("training.hcrf_window_step", "option", "docs/chapter2.md: stride of the HCRF's training windows",
            "a window every 5 frames (the window's own length, eq. 7's n = 5): windows that do not overlap"),
        Row("training.hcrf_range", "option", "docs/chapter2.md: the HCRF similarity's range", NAMED),
        Row("training.feature_units", "option", "docs/chapter2.md: the Phantom's units (mm, mm/s, mm/s^2)",
            "the device's units: OpenHaptics reports mm (issue 24 part 3)"),
        Row("training.*", "option", "docs/chapter2.md, docs/models.md: training size and fitting options",
            "a fitting option set before the first ch. 2 run (docs/models.md)"),
        Row("peg_route", "design", "docs/chapter2.md: the peg task's route", TASK),
        Row("square_side_m", "design", "docs/chapter2.md: the square task's side", TASK),
        Row("max_time_s", "design", "docs/chapter2.md: a trial's time limit",
            TIMEOUT),
        Row("negative_control", "design", "docs/chapter2.md: the zero-gain arm", ARMS),
        Row("tank_arm", "design", "docs/chapter2.md: the tank's own arm", ARMS),
        Row("models_dir", "design", "docs/chapter2.md: trained in the run (null) or a trained folder",
            "null: trained in the run on the training people"),
        Row("skill_*", "simulation", "docs/chapter2.md: the study's novices' skill", PEOPLE),
        Row("next_gesture", "simulation", "docs/chapter2.md: when the simulated operator starts the next gesture",
            PEOPLE),
        Row("arrival_tolerance_m", "simulation", "docs/chapter2.md: when the simulated operator has arrived",
            PEOPLE),
        Row("arm_stiffness_scale", "simulation", "docs/chapter2.md: the operators' arm stiffness", PEOPLE),
        Row("*", "option", "docs/chapter2.md: simulated operator and task options",
            UNCLASSIFIED),
    ),
    "ch3": (
        Row("expert_hidden", THESIS, "ch. 3: expert HCRF 9 hidden states"),
        Row("resident_hidden", THESIS, "ch. 3: resident HCRF 12 hidden states"),
        Row("window", THESIS, "eq. 15: the last n = 5 observations"),
        Row("smoothing", THESIS, "ch. 3: 3-point moving average of the gain"),
        Row("ms_min", THESIS, "eq. 17: MS in [-2500, 0]"),
        Row("ms_max", THESIS, "eq. 17: MS in [-2500, 0]"),
        Row("k_min", THESIS, "eq. 17: K in [0, 250] N/m"),
        Row("k_max", THESIS, "eq. 17: K in [0, 250] N/m"),
        Row("sigma2", "option", "eq. 13's sigma^2 (the thesis gives no value): docs/chapter3.md",
            "set by hand: a weak L2 prior (the thesis gives none)"),
        Row("max_iter", "option", "docs/chapter3.md: L-BFGS iterations of the HCRFs", "an L-BFGS budget set by hand"),
        Row("ms_calibration_percentile", "pretest_cohort",
            "docs/chapter3.md: the 'calibrated' MS_min = this percentile of the R-NG residents' scores",
            "used by the 'calibrated' compare option only"),
        Row("ms_range", "option", "docs/chapter3.md: 'thesis' the printed range; 'pretest' the thesis's recipe "
                                  "(MS_min = the balanced window-recognition-error threshold of the pretest cohort)",
            "the thesis's recipe ('pretest', ch. 3: the range 'selected based on ... a pretest user study')"),
        Row("pretest_experts", "pretest_cohort", "docs/chapter3.md: the pretest cohort's experts (ms_range 'pretest')",
            "the pretest cohort's size: other people than every arm (asserted)"),
        Row("pretest_residents", "pretest_cohort",
            "docs/chapter3.md: the pretest cohort's residents (ms_range 'pretest')",
            "the pretest cohort's size: other people than every arm (asserted)"),
        Row("pretest_seed", "design", "the pretest cohort's entropy (disjoint from every arm, asserted)",
            "any value, recorded; disjoint from every arm (asserted)"),
        Row("experts", "design", "ch. 3: 5 experts", "the thesis's 5"),
        Row("residents_lbg", "design", "ch. 3: 7 residents with LbG", "the thesis's 7"),
        Row("residents_ng", "design", "ch. 3: 7 residents without guidance", "the thesis's 7"),
        Row("trials", "design", "trials per person", "recorded; the same for every person"),
        Row("seed", "design", "identity and noise seeds (any value; recorded)", "any value, recorded"),
        Row("path", "design", "docs/drilling.md: the drill path through the femur", TASK),
        Row("spacing_m", "design", "docs/drilling.md: the bone voxel spacing (CT-like resolution)", TASK),
        Row("cortical_thickness_m", "simulation", "docs/drilling.md: the femur's cortical layer",
            "the bone model's 3 mm cortical wall (docs/drilling.md); the same bone in every arm"),
        Row("noise_std", "simulation", "docs/drilling.md: the residents' force noise", PEOPLE),
        Row("max_time_s", "design", "docs/chapter3.md: a trial's time limit",
            TIMEOUT),
        Row("feature_units", "option", "docs/chapter3.md: the Phantom's units (mm, mm/s, N)",
            "the device's units: OpenHaptics reports mm (issue 24 part 3)"),
        Row("similarity", "option", "docs/chapter3.md: MS from the expert HCRF's score", NAMED),
        Row("discrimination", "option", "docs/chapter3.md: the skill discrimination rule", NAMED),
        Row("cross_validation", "design", "docs/chapter3.md: how the discrimination is cross-validated",
            "trial-wise as the thesis reports it; subject-wise as an option (docs/chapter3.md)"),
        Row("compare_options", "design", "docs/chapter3.md: the option arms run beside the thesis's", ARMS),
        Row("*", "option", "docs/chapter3.md, docs/drilling.md: task, material and model options",
            UNCLASSIFIED),
    ),
    "ch4": (
        Row("modes", THESIS, "ch. 4 Table 7: NG, SG-VIC, MG-VIC"),
        Row("training.n_mix", THESIS, "ch. 4.3.1: 2 mixtures"),
        Row("training.bic_*", THESIS, "ch. 4.3.1: states by BIC (the grid and its extension: docs/chapter4.md)"),
        Row("training.n_states", THESIS, "ch. 4.3.1: states by BIC (None)"),
        Row("training.filter_window", THESIS, "ch. 4: 5-point moving average of the gains"),
        Row("training.setpoints", THESIS, "eq. 19-22: lambda_theta_s, lambda_theta_p over (theta, theta_dot)"),
        Row("training.setpoint_model", THESIS, "ch. 4.3.1: HMM-GMR trained with SEDS"),
        Row("training.gmr_weights", THESIS, "eq. 20: h_i the normalised forward variable"),
        Row("training.s_min_percentile", "pretest_cohort",
            "S_min = this percentile of the pretest novices' window scores (training.calibration_runs "
            "novices, other people: docs/chapter4.md)", "used by s_range 'percentile' only, on the pretest cohort"),
        Row("training.calibration_runs", "pretest_cohort",
            "the pretest cohort: novices for S_min, held-out expert runs for S_max (median), disjoint people; "
            "with s_range 'pretest' also as many experts who gave no demonstration",
            "the pretest cohort's size: other people than every arm and the demonstrators (asserted)"),
        Row("training.s_range", "option", "docs/chapter4.md: 'percentile'; 'pretest' the thesis's recipe (S_min = "
                                          "the balanced window-recognition-error threshold of the pretest cohort)",
            "the thesis's recipe ('pretest')"),
        Row("training.stiffness_max", "option", "K_LbG top, set by hand (rule: training.stiffness_max: rule)",
            "set by hand; 'rule' (rule.training.stiffness_max) is the pre-registered value"),
        Row("training.damping_max", "option",
            "B_LbG top, set by hand and cut 0.05 -> 0.01 after seeing results (rule: training.damping_max: rule)",
            "set by hand after results; 'rule' (rule.training.damping_max) is the pre-registered value"),
        Row("training.seed", "design", "identity seeds of the training people (disjoint from the study's, asserted)",
            "any value, recorded; disjoint from the study's people (asserted)"),
        Row("training.track_seed", "design", "first training track (disjoint from the test tracks, asserted)",
            "any value, recorded; disjoint from the test tracks (asserted)"),
        Row("training.tracks.robot_radius_m", "device_constant",
            "DaNI robot's body radius (lbg_net/sim/world/tracks.py)", "the robot's size"),
        Row("training.tracks.*", "design", "the training tracks' generator (the study's tracks.*)", TASK),
        Row("training.demonstrations", "design", "docs/chapter4.md: demonstrations recorded",
            "the training set's size (the thesis: 11 users x 3 runs; fewer here for compute), recorded"),
        Row("training.experts", "design", "docs/chapter4.md: demonstrating experts", "the training set's size"),
        Row("training.training_tracks", "design", "docs/chapter4.md: tracks the demonstrations drive",
            "the training set's size; disjoint from the test tracks (asserted)"),
        Row("training.track", "design", "docs/chapter4.md: random training tracks (thesis: 'a random track')",
            TASK),
        Row("training.subject_spread", "simulation", "docs/chapter4.md: the demonstrators' spread", PEOPLE),
        Row("training.n_iter", "option", "docs/chapter4.md: EM iterations", EM_CAP),
        Row("training.tol", "option", "docs/models.md: EM's tolerance (log-likelihood gain per iteration)",
            "hmmlearn's default tolerance, 1e-2"),
        Row("training.init_refine", "option", "docs/models.md: Viterbi re-segmentation rounds before EM",
            "one round, set by hand (the class default is 5)"),
        Row("training.min_covar", "option", "docs/chapter4.md, Covariance floor",
            "the floor with the largest leave-one-drive-out held-out LL of the demonstrations (1e-4, 1e-3, 1e-2; "
            "ties within 0.1 nat: the larger): training data only"),
        Row("training.seds_stability_margin", "option", "docs/models.md: SEDS's epsilon",
            "the SEDS class default, fixed before any ch. 4 run"),
        Row("training.setpoint_check_starts", "design", "docs/models.md: random starts of the convergence check",
            "a check, not a parameter: issue 23's 1 000 random starts (fewer in CI configs)"),
        Row("training.*", "option", "docs/chapter4.md: training size and EM options",
            UNCLASSIFIED),
        Row("subjects", "design", "ch. 4: the thesis's subject count; fewer in the CI-sized configs",
            "the thesis's count, or a CI size (recorded)"),
        Row("trials", "design", "thesis: 'a random track' per mode; tracks per subject and mode",
            "one random track per subject and mode as the thesis"),
        Row("seed", "design", "identity and noise seeds of the study's people (any value; recorded)",
            "any value, recorded"),
        Row("track_seed", "design", "first test track", "any value, recorded; disjoint from the training tracks "
                                                        "(asserted)"),
        Row("tracks.robot_radius_m", "device_constant", "DaNI robot's body radius (lbg_net/sim/world/tracks.py)",
            "the robot's size"),
        Row("tracks.*", "design", "docs/chapter4.md: random slalom generator (thesis: 'a random track')", TASK),
        Row("world", "design", "docs/chapter4.md: a fixed world file instead of random tracks (null: random)", TASK),
        Row("paired_noise", "design", "docs/chapter4.md: every arm of a subject on the same tracks and noise",
            "a within-subject design: the arms differ in the guidance only"),
        Row("models", "design", "docs/chapter4.md: trained in the run (null) or a trained folder",
            "null: trained in the run on the demonstrators"),
        Row("guidance.mode", "design", "set per arm by the study", ARMS),
        Row("guidance.steer.*", "design", "constant mode only; unused by NG/SG-VIC/MG-VIC",
            "read by a constant-mode arm only (a protocol condition's design); no thesis arm reads it"),
        Row("guidance.pedal.*", "design", "constant mode only; unused by NG/SG-VIC/MG-VIC",
            "read by a constant-mode arm only (a protocol condition's design); no thesis arm reads it"),
        Row("guidance.steer_torque_limit_nm", "device_constant",
            "the guidance's wheel torque ceiling, below the wheel's 3 N·m (lbg_net/guidance/wheel.py)",
            "a ceiling below the wheel's own torque limit"),
        Row("guidance.pedal_gain_scale", "option", "a number given by hand (rule: guidance.pedal_gain_scale: rule)",
            "set by hand; 'rule' (rule.guidance.pedal_gain_scale) is the pre-registered value"),
        Row("guidance.pedal_torque_limit_nm", "device_constant",
            "the guidance's pedal torque ceiling, below the pedal's 2 N·m (lbg_net/guidance/wheel.py)",
            "a ceiling below the pedal's own torque limit"),
        Row("guidance.steer_gain_scale", THESIS, "eq. 35 as printed: K_LbG / (d sin phi), no scale (1)"),
        Row("guidance.*_stiffness_max", "option", "lbg_net/guidance/wheel.py: the rendered stiffness ceiling",
            "a safety ceiling above the largest stiffness the law can ask (rule.guidance.*_stiffness_ask): "
            "it never binds in the study"),
        Row("guidance.*_damping_max", "option", "lbg_net/guidance/wheel.py: the rendered damping ceiling",
            "a safety ceiling above the largest damping the law can ask (rule.guidance.*_damping_ask): "
            "it never binds in the study"),
        Row("guidance.valid_for_s", "option", "lbg_net/guidance/wheel.py: a command's lifetime",
            "safety: a command outlives its sender by 0.1 s (5 guidance cycles at 50 Hz), then the device "
            "drops it; the lock-step study never reaches it"),
        Row("guidance.obstacle.range_max_m", "device_constant", "PING))) datasheet range, 3 m (docs/chapter4.md)",
            "the sensor's range"),
        Row("guidance.obstacle.lateral_floor_m", "option", "docs/chapter4.md: the floor of d sin phi in eq. 35",
            "below the robot's radius (0.18 m): it binds only on a course that hits the obstacle"),
        Row("guidance.obstacle.pedal_without_obstacle", "option", "docs/chapter4.md: eq. 36's factor without an echo",
            "no echo, no obstacle term: eq. 36's distance factor is 0"),
        Row("guidance.*", "option", "docs/chapter4.md: gain scales, clamps and the obstacle floor of eq. 35-38",
            UNCLASSIFIED),
        Row("skill_spread", "simulation", "docs/chapter4.md: the novices' spread", PEOPLE),
        Row("compliance_sd", "simulation", "docs/chapter4.md: the novices' compliance with a guidance force", PEOPLE),
        Row("negative_control", "design", "docs/chapter4.md: the zero-gain arm", ARMS),
        Row("recognition.enabled", "design", "docs/chapter4.md: the recognition report (ch. 4's 85.2 %)", ARMS),
        Row("recognition.*", "option", "docs/chapter4.md: the recognition models (null: the training's K)",
            "null: the training's K and mixtures; 10 EM iterations set by hand"),
        Row("max_time_s", "design", "docs/chapter4.md: a drive's time limit",
            "a time-out far above every drive's completion time (a drive that hits it is reported)"),
        Row("odometry.model", "option", "docs/chapter4.md, Sensors: dead-reckoned wheel odometry",
            "the robot's real sensor (issue 23); 'truth' the oracle option"),
        Row("odometry.*", "simulation", "docs/chapter4.md, Sensors: the odometry's error model (rolling-radius "
                                        "error, slip: assumptions)", "a model of the robot's wheels; the same "
                                                                     "robot in every arm"),
        Row("ultrasonic.*", "device_constant", "PING))) datasheet and pan servo (docs/chapter4.md, Sensors)",
            "the sensor's datasheet"),
        Row("sizing.zeta", "option", "the damping ratio the VIC tops are sized for (a well-damped second-order "
                                     "response, zeta = 0.7; docs/preregistration.md)",
            "the textbook well-damped ratio 0.7 (about 5 % overshoot), fixed before the rule's first run"),
        Row("sizing.reference_lateral_m", "device_constant",
            "null: d_ref = tracks.robot_radius_m (docs/preregistration.md)", "the robot's size"),
        Row("sizing.tank_angle_rad", "device_constant",
            "null: the teleop's full-lock angle (rule.full_lock_rad; docs/preregistration.md)",
            "the teleop mapping's full lock"),
        Row("passivity", THESIS, "ch. 4: eq. 35-38 rendered without a tank ('none'); 'tank' the project's "
                                 "default (docs/passivity.md)"),
        Row("tank_arm", "design", "the tank measured as its own arm beside passivity: none (docs/preregistration.md)",
            ARMS),
        Row("tank", "option", "WHEEL_TANK, sized by hand after results (docs/passivity.md), or 'device' (rule)",
            "used by the tank arm only; 'device': rule.tank.max_j"),
        Row("tank.*", "option", "WHEEL_TANK, sized by hand after results (docs/passivity.md)",
            "used by the tank arm only; sized by hand after results"),
        Row("pedal_tank", "option", "null: the pedal shares tank's size; tank: device sizes it from the pedal "
                                    "(rule.pedal_tank.max_j)", "used by the tank arm only"),
        Row("pedal_tank.*", "option", "a pedal tank given by hand", "used by the tank arm only"),
        Row("*", "option", "docs/chapter4.md: simulated people and world options",
            UNCLASSIFIED),
    ),
}
