"""`lbg-net study run|report|plan PROTOCOL`: run a study protocol with people or simulated
subjects, and its analysis (docs/studies.md).

    lbg-net study plan ch4.yaml --subject S03            # a shipped protocol by name, or a path
    lbg-net study run configs/studies/ch4.yaml --simulated-subjects 20
    lbg-net study run configs/studies/ch4.yaml --subject S03 [--resume]      # live rig
    lbg-net study report configs/studies/ch4.yaml
"""

from __future__ import annotations

DEFAULT_ROOT = "results/studies"
PROTOCOL_HELP = "study protocol YAML: a path, or the name of a shipped one (configs/studies/: ch4_small.yaml)"


def register(sub) -> None:
    from lbg_net.commands.introspect import add_identity_options

    p = sub.add_parser("study", help="run a study protocol (people or simulated subjects) and its analysis")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, help="run, report or plan")
    run = verbs.add_parser("run", help="walk a subject's (or N simulated subjects') trials, storing one row each")
    run.add_argument("protocol", help=PROTOCOL_HELP)
    who = run.add_mutually_exclusive_group(required=True)
    who.add_argument("--subject", help="subject ID (S01...) of the live session")
    who.add_argument("--simulated-subjects", type=int, metavar="N", help="run subjects 1..N with simulated people")
    run.add_argument("--simulated", action="store_true", help="run --subject with a simulated person")
    run.add_argument("--resume", action="store_true", help="continue after the last finished trial")
    run.add_argument("--out", default=DEFAULT_ROOT, help="root of the per-study results stores")
    run.add_argument("--quiet", action="store_true", help="no per-trial lines")
    add_identity_options(run, identity_default="experimenter",
                         identity_help="who the live executor is on a secured hub (the ACL lets the experimenter "
                                       "set parameters and put trial markers)")
    run.set_defaults(func=main_run)
    rep = verbs.add_parser("report", help="the protocol's statistics and charts from its results store")
    rep.add_argument("protocol", help=PROTOCOL_HELP)
    rep.add_argument("--out", default=DEFAULT_ROOT, help="root of the per-study results stores")
    rep.add_argument("--to", default=None, help="report folder (default: <store>/report)")
    rep.set_defaults(func=main_report)
    plan = verbs.add_parser("plan", help="print the schedule (orders, trials, rests) without running anything")
    plan.add_argument("protocol", help=PROTOCOL_HELP)
    plan.add_argument("--subject", default=None, help="one subject (default: every subject's order)")
    plan.set_defaults(func=main_plan)


def main_run(args) -> int:
    from lbg_net.errors import ConfigError
    from lbg_net.study.protocol.schedule import run_order
    from lbg_net.study.protocol.session import LinePrompter, run_session
    from lbg_net.study.protocol.store import ResultsStore
    from lbg_net.study.protocol.tasks import COLUMNS

    protocol = _load_checked(_find(args))
    store = ResultsStore(args.out, protocol.name, args.protocol, COLUMNS[protocol.task])
    log = (lambda _msg: None) if args.quiet else (lambda msg: print(msg, flush=True))
    if store.torn_bytes:
        log(f"cut {store.torn_bytes} bytes of a torn last row from {store.folder / 'trials.csv'}")
    if args.simulated_subjects is not None:
        n = args.simulated_subjects
        if not 1 <= n <= protocol.subjects:
            raise ConfigError(f"must be 1..{protocol.subjects} (the protocol's subjects), got {n}",
                              key="--simulated-subjects")
        subjects, simulated = run_order(protocol, list(protocol.subject_ids()[:n])), True
    else:
        subjects, simulated = [args.subject], args.simulated
    if simulated:
        from lbg_net.study.protocol.simulated import simulated_executor

        executor, prompter = simulated_executor(protocol, args.protocol, store.folder, log), LinePrompter(log)
    else:
        from lbg_net.commands.introspect import tool_security
        from lbg_net.ops.study_live import KeyQueue, LiveExecutor, TerminalPrompter

        keys = KeyQueue()   # one reader of the terminal for the prompts and the keys during trials
        prompter = TerminalPrompter(keys)
        executor = LiveExecutor(protocol, args.protocol, store.folder, args.subject, keys=keys, prompter=prompter,
                                security=lambda endpoints: tool_security(args, endpoints))
    try:
        for subject in subjects:
            result = run_session(protocol, subject, executor, store, prompter, resume=args.resume)
            if result.ran == 0 and result.left == 0:
                log(f"subject {subject}: nothing left to run")
    finally:
        executor.close()
    log(f"store: {store.folder / 'trials.csv'} ({len(store.rows())} rows)")
    return 0


def main_report(args) -> int:
    from lbg_net.study.protocol.analysis import report
    from lbg_net.study.protocol.schema import load_protocol

    protocol = load_protocol(_find(args))
    files = report(protocol, args.protocol, args.out, args.to)
    print(files.text)
    print(f"\nreport in {files.tables[0].parent}/ (table.txt, table.md, *.csv, {len(files.plots)} charts)")
    return 0


def _find(args) -> str:
    """The protocol file: a path, or the bare name of a shipped one (configs/studies);
    ``args.protocol`` is set to it, for everything that reads the file after."""
    from lbg_net.commands.setups import find_protocol

    args.protocol = find_protocol(args.protocol)
    return args.protocol


def _load_checked(file: str):
    """The protocol, its conditions checked against its live setup's guidance service; the
    uneven-counterbalancing warning printed."""
    from lbg_net.ops.study_params import check_conditions
    from lbg_net.study.protocol.schema import counterbalancing_warning, load_protocol

    protocol = load_protocol(file, warn=False)
    check_conditions(protocol, file)
    warning = counterbalancing_warning(protocol)
    if warning:
        print(f"warning: {file}: {warning}", flush=True)
    return protocol


def main_plan(args) -> int:
    from lbg_net.study.protocol.schedule import schedule_for

    protocol = _load_checked(_find(args))
    for subject in [args.subject] if args.subject else protocol.subject_ids():
        s = schedule_for(protocol, subject)
        print(f"{subject}: {s.group}: {' > '.join(s.order)} ({len(s.trials)} trials)")
        if args.subject:
            for plan in s.trials:
                rest = f"  [rest {plan.rest_before_s:g} s]" if plan.rest_before_s else ""
                print(f"  {plan.describe()}{rest}")
    return 0
