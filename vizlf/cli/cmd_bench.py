"""``vizlf bench <name>``: benchmarks, one module ``bench_<name>.py`` each."""

from __future__ import annotations


def register(subparsers) -> None:
    from vizlf.cli import discover

    parser = subparsers.add_parser(
        "bench", help="run a benchmark (prints a table, writes JSON)",
        description="Benchmarks: medians over repeats, ratios against a baseline "
                    "measured in the same run.")
    sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK")
    for module in discover("bench_"):
        module.register(sub)
    parser.set_defaults(func=lambda args: _no_benchmark(parser))


def _no_benchmark(parser) -> int:
    parser.print_help()
    return 2
