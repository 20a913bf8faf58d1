"""`lbg-net drill-demo [--save FILE.rrd] [--out DIR]`: one simulated expert and one resident
drill the femur phantom; metrics, skill discrimination, necrosis events, X-rays in Rerun."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("drill-demo", help="simulated expert and resident drilling the femur phantom (ch. 3)")
    p.add_argument("--save", default=None, metavar="FILE.rrd", help="write the Rerun recording here")
    p.add_argument("--out", default=None, metavar="DIR", help="write front/side/top X-ray PNGs here")
    p.add_argument("--path", choices=("head", "shallow", "core"), default="head",
                   help="planned path: head (14 mm), shallow (10 mm, fastest) or core (every layer, 48 mm)")
    p.add_argument("--train-trials", type=int, default=2,
                   help="trials per skill level to train the HCRFs on (default 2)")
    p.add_argument("--guided", action="store_true", help="guide the resident with LbG (expert HCRF)")
    p.add_argument("--ms-range", choices=("thesis", "calibrated"), default="thesis",
                   help="eq. 17 range: thesis MS in [-2500, 0] (default) or MS_min calibrated on the "
                        "training residents (5th percentile of their MS)")
    p.add_argument("--seed", type=int, default=0, help="seed of the phantom, the subjects and the models")
    p.add_argument("--spacing", type=float, default=0.5e-3, help="phantom voxel size (m)")
    p.add_argument("--cortical", type=float, default=0.003, help="cortical thickness (m)")
    p.add_argument("--max-time", type=float, default=90.0, help="trial time limit (s)")
    p.set_defaults(func=main)


def main(args) -> int:
    import sys
    from dataclasses import replace

    import numpy as np

    from lbg_net.control.modulation import CH3_DRILLING
    from lbg_net.guidance.drilling import DrillingLbG, SkillModelParams, SkillModels, pretest_ms_min
    from lbg_net.sim.operators.drilling import SKILL_LEVELS, DrillTrialSetup, drilling_world, run_trial
    from lbg_net.study.ch3 import trial_metrics

    if args.train_trials < 1:
        print("lbg-net drill-demo: --train-trials must be >= 1", file=sys.stderr)
        return 2
    if not args.max_time > 0:
        print("lbg-net drill-demo: --max-time must be > 0", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    setup = DrillTrialSetup(max_time_s=args.max_time)
    volume, path = drilling_world(args.spacing, args.cortical, args.path, seed=args.seed)
    skills = {level: SKILL_LEVELS[level].draw(rng) for level in ("expert", "resident")}

    print(f"training skill models on {args.train_trials} trial(s) per level ...", flush=True)
    training = {level: [run_trial(volume, path, SKILL_LEVELS[level].draw(rng), rng, setup=setup)
                        for _ in range(args.train_trials)] for level in skills}
    models = SkillModels(SkillModelParams(max_iter=60, random_state=args.seed)).fit(
        training["expert"], training["resident"])
    modulation = CH3_DRILLING
    if args.ms_range == "calibrated":
        modulation = replace(CH3_DRILLING, s_min=min(pretest_ms_min(models.expert_, training["resident"]), -1e-6))
    guidance = DrillingLbG(models.expert_, modulation=modulation) if args.guided else None
    if args.guided:
        print(f"eq. 17: MS in [{modulation.s_min:.3g}, {modulation.s_max:g}] -> K in "
              f"[{modulation.k_min:g}, {modulation.k_max:g}] N/m")

    trials = {
        "expert": run_trial(volume, path, skills["expert"], rng, setup=setup),
        "resident": run_trial(volume, path, skills["resident"], rng, guidance=guidance, setup=setup,
                              keep_volume=True),
    }
    for name, trial in trials.items():
        m = trial_metrics(trial)
        print(f"\n{name}{' (LbG)' if name == 'resident' and args.guided else ''}: "
              f"{'completed' if trial.completed else 'NOT completed'} in {m['time_s']:.2f} s, "
              f"RMSE {m['rmse_mm']:.2f} mm, average temperature {m['temperature_c']:.2f} C "
              f"(peak {m['peak_temperature_c']:.2f} C), removed {m['removed_mg']:.1f} mg, "
              f"mean gain {m['mean_gain_n_m']:.3g} N/m")
        scores = models.trial_scores(trial)
        votes = ", ".join(f"{k} {v}" for k, v in scores.label_votes().items())
        print(f"  skill discrimination: {models.classify(trial)} (mean MS expert HCRF {scores.expert_ms.mean():.3f}, "
              f"resident HCRF {scores.resident_ms.mean():.3f}; per recognised label: {votes})")
        if trial.necrosis_events:
            for e in trial.necrosis_events:
                print(f"  necrosis: above {e.threshold.temperature_c:g} C for {e.time_above_s:.1f} s "
                      f"at t = {e.time_s:.2f} s ({e.temperature_c:.1f} C)")
        else:
            print("  necrosis: no threshold crossed")

    drilled = trials["resident"].drilled_volume
    if args.save:
        from lbg_net.viz.drilling import save_rrd

        entities = save_rrd(args.save, drilled, path, trials)
        print(f"\nwrote {args.save} ({len(entities)} entities)")
    if args.out:
        from lbg_net.viz.drilling import save_xray_pngs

        for p in save_xray_pngs(args.out, drilled, path, trials):
            print(f"wrote {p}")
    return 0
