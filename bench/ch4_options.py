"""The measured effect of every chapter 4 option, beside the default measured in the same run.

Each variant is configs/experiments/ch4.yaml (one trial per subject, no
recognition, no control arm) with one option changed; variants that do not
change the training reuse the default's models. Prints one Markdown row per
variant: Table 7 metrics per mode, the ANOVA p, and how many of the thesis's
stated effects were reproduced / not reproduced / reversed.

    python bench/ch4_options.py --out results/ch4_options [--only default,paired_noise] [--jobs 2]
"""

from __future__ import annotations

import argparse
import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "configs" / "experiments" / "ch4.yaml"
TIGHT = str(ROOT / "configs" / "worlds" / "slalom_tight.yaml")

#: name -> (overrides of the base config, reuses the default's models)
VARIANTS = {
    "default": ({}, False),
    "setpoints: context": ({"training": {"setpoints": "context"}}, False),
    "setpoints: policy": ({"training": {"setpoints": "policy"}}, False),
    "n_states: 25 (no BIC)": ({"training": {"n_states": 25}}, False),
    "gmr_weights: joint": ({"training": {"gmr_weights": "joint"}}, False),
    "gmr_weights: input": ({"training": {"gmr_weights": "input"}}, False),
    "track: fixed (train and test on slalom_tight)": ({"world": TIGHT, "training": {"track": "fixed"}}, False),
    "steer guidance only (pedal_gain_scale: 0)": ({"guidance": {"pedal_gain_scale": 0.0}}, True),
    "pedal guidance only (steer_gain_scale: 0)": ({"guidance": {"steer_gain_scale": 0.0}}, True),
    "paired_noise: false": ({"paired_noise": False}, True),
    "compliance_sd: 0 (plain spring-damper arms)": ({"compliance_sd": 0.0}, True),
}


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base.get(k, {}), v) if isinstance(v, dict) else v
    return out


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")[:40]


def run_variant(name: str, out: Path, subjects: int, models: Path | None) -> Path:
    from lbg_net.study.runner import run_study

    over, _ = VARIANTS[name]
    cfg = _merge(yaml.safe_load(BASE.read_text()), {"trials": 1, "subjects": subjects, "negative_control": False,
                                                    "recognition": {"enabled": False}})
    cfg = _merge(cfg, over)
    if models is not None:
        cfg["models"] = str(models)
    folder = out / _slug(name)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "variant.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    run_study(path, folder, quiet=True)
    return folder


def summary_row(name: str, folder: Path) -> str:
    means = {(r["metric"], r["mode"]): r for r in csv.DictReader(open(folder / "means.csv"))}
    anova = {r["metric"]: r for r in csv.DictReader(open(folder / "anova.csv"))}
    cells = []
    for metric in ("obstacles_hit_pct", "time_s", "closeness_m"):
        m = [f"{float(means[(metric, mode)]['mean']):.3g}" for mode in ("NG", "SG-VIC", "MG-VIC")]
        cells.append(" / ".join(m) + f" (p {float(anova[metric]['p']):.3g})")
    verdicts = (folder / "thesis_comparison.md").read_text()
    counts = {v: sum(row.rstrip().endswith(f"| {v} |") or f"| {v} (" in row for row in verdicts.splitlines())
              for v in ("reproduced", "not reproduced", "reversed")}
    return f"| {name} | " + " | ".join(cells) + f" | {counts['reproduced']} / {counts['not reproduced']} / " \
                                                 f"{counts['reversed']} |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="results/ch4_options")
    ap.add_argument("--only", default=None, help="comma-separated variant names (default: all)")
    ap.add_argument("--subjects", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args(argv)
    out = Path(args.out)
    names = list(VARIANTS) if args.only is None else [n.strip() for n in args.only.split(",")]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        print(f"unknown variants {unknown} (known: {list(VARIANTS)})", file=sys.stderr)
        return 2
    models = out / _slug("default") / "models" / "inference.yaml"
    needed = "default" in names or (any(VARIANTS[n][1] for n in names) and not models.exists())
    folders = {"default": run_variant("default", out, args.subjects, None)} if needed else {}
    rest = [n for n in names if n != "default"]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {n: pool.submit(run_variant, n, out, args.subjects, models if VARIANTS[n][1] else None)
                   for n in rest}
        folders |= {n: f.result() for n, f in futures.items()}
    print("| variant | NC % NG / SG / MG (p) | TC s (p) | AC m (p) | thesis effects reproduced / not / reversed |")
    print("|---|---|---|---|---|")
    for n in names:
        print(summary_row(n, folders[n]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
