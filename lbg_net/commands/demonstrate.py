"""`lbg-net demonstrate {ch2,ch4} --out DIR`: record expert demonstrations in
simulation with guidance off, segment/label them, and train the models the
guidance modes need (writes model files and the inference YAMLs)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demonstrate", help="record simulated expert demonstrations and train the skill models")
    p.add_argument("chapter", choices=["ch2", "ch4"], help="ch2: stylus gestures; ch4: wheel/pedal driving")
    p.add_argument("--out", required=True, help="folder for the model files and inference YAML")
    p.add_argument("--world", default=None, help="ch4: world YAML (default: the shipped slalom)")
    p.add_argument("--quick", action="store_true", help="fewer demonstrations and iterations")
    p.set_defaults(func=main)


def main(args) -> int:
    from lbg_net.logsetup import setup_logging

    setup_logging()
    if args.chapter == "ch2":
        from lbg_net.training.stylus import demonstrate

        print(demonstrate(args.out, args.quick))
        return 0
    from lbg_net.ops.demo import shipped_config
    from lbg_net.study.ch4 import preregistered_training
    from lbg_net.trials.drive import DriveSetup
    from lbg_net.training.drive import DriveTrainingConfig, train_drive_models

    world = args.world or shipped_config("worlds/slalom.yaml")
    cfg = preregistered_training(DriveTrainingConfig(demonstrations=4, n_iter=8) if args.quick
                                 else DriveTrainingConfig())
    print(train_drive_models(DriveSetup.from_world_file(world), args.out, cfg))
    return 0
