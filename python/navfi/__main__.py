"""``python -m navfi run FILE``: a Gymnasium campaign, with navfi run's flags.

    python -m navfi run campaigns/gym-frozenlake.toml --workers 2 --report report/

Every other command (plan, report, export, merge, status, slurm) is the ``navfi`` binary's
and works on the stores this writes. Exit status: 0 done, 2 bad input (the campaign, the
environment, a flag), 1 anything else.
"""

from __future__ import annotations

import argparse
import json
import sys


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m navfi", description="Fault campaigns on Gymnasium environments (env = \"gymnasium\").")
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run or resume a Gymnasium campaign into a store")
    worker = commands.add_parser("_worker", help=argparse.SUPPRESS)
    for command in (run, worker):
        command.add_argument("campaign", help="the campaign file")
        command.add_argument("--store", help="the store (default: the campaign file's name with .sqlite, here)")
        command.add_argument("--repetitions", type=int, help="repetitions per point instead of the file's")
        command.add_argument("--shard", help="run only shard K of N (K from 0), one store per shard; navfi merge joins them")
        command.add_argument("--stop-after", type=int, help=argparse.SUPPRESS)
    run.add_argument("--workers", "--threads", dest="workers", type=int, default=1, help="worker processes (default 1; --threads is the same)")
    run.add_argument("--report", help="also write the report into this directory when done")
    run.add_argument("--progress", action="store_true", help="progress lines on stderr (on by default; kept for navfi run's flags)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    worker.add_argument("--quiet", action="store_true")
    bench = commands.add_parser("bench", help="benchmarks: `bench gym`, steps a second of a Gymnasium campaign against an onnxruntime loop")
    bench.add_argument("what", choices=["gym"])
    bench.add_argument("--campaign", default=None, help="the Gymnasium campaign (default: campaigns/gym-minigrid-doorkey.toml)")
    bench.add_argument("--workers", type=int, default=2)
    bench.add_argument("--rounds", type=int, default=3)
    bench.add_argument("--repetitions", type=int, default=200, help="trials a loop")
    return parser


def main(argv: "list[str] | None" = None) -> int:
    args = _parser().parse_args(argv)
    from . import gym_campaign

    try:
        if args.command == "bench":
            from . import gym_bench

            args.campaign = args.campaign or gym_bench.DEFAULT_CAMPAIGN
            return gym_bench.main(args)
        if args.command == "_worker":
            ran, skipped, seconds, stopped = gym_campaign.run_worker(
                args.campaign, args.store, args.repetitions, args.shard, args.stop_after, not args.quiet
            )
            print(json.dumps({"ran": ran, "skipped": skipped, "seconds": seconds, "stopped": stopped}))
            return 0
        summary = gym_campaign.run(
            args.campaign,
            store=args.store,
            workers=args.workers,
            repetitions=args.repetitions,
            shard=args.shard,
            report=args.report,
            progress=not args.quiet,
            stop_after=args.stop_after,
        )
    except ValueError as error:
        print(f"navfi: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"navfi: error: {error}", file=sys.stderr)
        return 1
    print(
        f"{summary['campaign']}: {summary['ran']} trials run, {summary['skipped']} already in {summary['store']} "
        f"({summary['seconds']:.1f} s on {summary['workers']} worker{'s' if summary['workers'] != 1 else ''})"
        + ("; stopped early, run again to resume" if summary["stopped"] else ""),
        file=sys.stderr,
    )
    if "report" in summary:
        print(f"report: {summary['report']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
