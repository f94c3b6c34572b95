"""`drake-phri log-to-bag`: a run-hardware log as a ROS bag, for rqt_bag and PlotJuggler.

  drake-phri log-to-bag --log runs/pr2.npz --bag runs/pr2.bag
  drake-phri log-to-bag --log runs/pr2.npz --bag runs/pr2.npz.bag --append   # the ROS run's bag

The topics and messages: drake_phri/hardware/run_log_bag.py. The bag is written
atomically; without --append an existing --bag is refused (--force replaces it).
Exit 0 on success, 2 on a bad input (one line naming it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--log",
        required=True,
        help="the run log: run-hardware's .npz (where a crashed run left none, its .jsonl is read)",
    )
    parser.add_argument("--bag", required=True, help="the bag to write (or to add to)")
    how = parser.add_mutually_exclusive_group()
    how.add_argument(
        "--append",
        action="store_true",
        help="add the run log's topics to the existing --bag (the bridge's bag of the run)",
    )
    how.add_argument("--force", action="store_true", help="replace an existing --bag")


def _fail(message: str) -> int:
    print(f"drake-phri log-to-bag: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(args: argparse.Namespace) -> int:
    from drake_phri.hardware.run_log_bag import topic_summary, write_run_log_bag
    from drake_phri.learning.artifacts import ArtifactError
    from drake_phri.outputs import check_output_file

    log, bag = Path(args.log), Path(args.bag)
    if not log.is_file() and not log.with_name(log.name + ".jsonl").is_file():
        return _fail(f"--log {log}: no such run log (nor {log.name}.jsonl)")
    try:
        check_output_file(bag, "--bag")
    except ValueError as err:
        return _fail(str(err))
    if args.append and not bag.is_file():
        return _fail(f"--bag {bag}: no bag to append to (leave out --append to write one)")
    if not args.append and not args.force and bag.exists():
        return _fail(f"--bag {bag}: exists; --append adds to it, --force replaces it")
    try:
        path = write_run_log_bag(log, bag, append=args.append)
    except ArtifactError as err:
        return _fail(str(err))
    print(f"log-to-bag: {path}: {topic_summary(path)}")
    return EXIT_OK


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="drake-phri log-to-bag", description=__doc__)
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
