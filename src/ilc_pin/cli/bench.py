"""``ilc-pin bench``: the package's IK against SciPy SLSQP and pink, then the learning loop.

Prints the tables of :func:`ilc_pin.bench.format_report` (progress on stderr) and, with
``--json FILE``, writes the same numbers as JSON. ``--laws`` runs :mod:`ilc_pin.bench.laws`
instead: trials to tolerance with Eq. 14 and with the identified-model law; ``--product``
:mod:`ilc_pin.bench.product`: whole processes against their floors and a SciPy SLSQP ILC.
Needs the ``bench`` extra
(``pip install 'ilc_pin[bench]'``: scipy, pin-pink) unless ``--solvers`` leaves the peers out.
"""

from __future__ import annotations

import argparse
import sys

from ..bench import SOLVERS, format_report, run_benchmark
from ..errors import ConfigurationError
from ..files import write_json_atomic

__all__ = ["add_arguments", "run"]


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats (default: %(default)s)")
    parser.add_argument(
        "--samples-a", type=int, default=61, help="samples of problem A (default: %(default)s)"
    )
    parser.add_argument(
        "--samples-b", type=int, default=100, help="samples of problem B (default: %(default)s)"
    )
    parser.add_argument(
        "--solvers",
        default=",".join(SOLVERS),
        help="comma-separated solvers to time (default: %(default)s)",
    )
    parser.add_argument(
        "--scaling",
        type=_ints,
        default=[61, 610, 6100],
        metavar="N,N,...",
        help="sample counts of the learning runs on A (default: 61,610,6100)",
    )
    parser.add_argument("--no-learning", action="store_true", help="skip the learning-loop part")
    parser.add_argument(
        "--laws",
        action="store_true",
        help="instead: trials to tolerance, Eq. 14 against the identified-model law, noise-free and noisy",
    )
    parser.add_argument(
        "--product",
        action="store_true",
        help="instead: whole ilc-pin processes against their floors and a SciPy SLSQP ILC "
        "(medians of --repeats)",
    )
    parser.add_argument(
        "--fast",
        action="store_true",
        help="instead: learning at speed on the simulated servo (the Panda's circle in 0.8 s and 0.5 s, the "
        "paper's arm), trials to 0.1 and 0.01 mm per law and with each part of the dynamic law off",
    )
    parser.add_argument(
        "--cases", metavar="C1,C2", help="--fast: only these cases (panda-0.8, panda-0.5, planar-8)"
    )
    parser.add_argument("--json", metavar="FILE", help="also write the table as JSON")


def run(args: argparse.Namespace) -> int:
    log = lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    if args.product:
        from ..bench.product import bench_product, format_product

        if args.repeats < 1:
            raise ConfigurationError("--repeats must be >= 1")
        report = bench_product(args.repeats, log=log)
        print(format_product(report))
        if args.json:
            write_json_atomic(args.json, report)
            print(f"wrote {args.json}")
        return 0
    if args.fast:
        from dataclasses import asdict

        from ..bench.fast import CASES, bench_fast, format_fast

        cases = [c.strip() for c in (args.cases or ",".join(CASES)).split(",") if c.strip()]
        unknown = [c for c in cases if c not in CASES]
        if unknown or not cases:
            raise ConfigurationError(f"--cases {args.cases!r}: choose among {', '.join(CASES)}")
        results = bench_fast(cases, log=log)
        print(format_fast(results))
        if args.json:
            write_json_atomic(args.json, [asdict(r) for r in results])
            print(f"wrote {args.json}")
        return 0
    if args.laws:
        from ..bench.laws import bench_laws, format_laws

        report = bench_laws(log=log)
        print(format_laws(report))
        if args.json:
            write_json_atomic(args.json, report)
            print(f"wrote {args.json}")
        return 0
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    if not solvers:
        raise ConfigurationError("--solvers is empty")
    report = run_benchmark(
        repeats=args.repeats,
        samples_a=args.samples_a,
        samples_b=args.samples_b,
        solvers=solvers,
        scaling=args.scaling,
        learning=not args.no_learning,
        log=log,
    )
    print(format_report(report))
    if args.json:
        write_json_atomic(args.json, report)
        print(f"wrote {args.json}")
    return 0
