"""Benchmarks behind ``raysensor bench``: what accuracy costs in time.

Each benchmark is a module with a function ``name(args) -> int`` (exit status) and one that adds its
arguments, registered in :data:`BENCHMARKS`; they share the small helpers of :mod:`.common`
(interleaved best-of timing, Markdown tables). The hard-case families that ``bench accuracy``
reports live in :mod:`.hard_cases`, the built-in scenes in :mod:`.models`, and the textbook sphere
that ``Scene(method="textbook")`` casts with in :mod:`.textbook`. The core never imports this package.
"""

from __future__ import annotations

import argparse

from . import accuracy, effects, latency, sensors, speed, textbook  # textbook: registers Scene(method="textbook")

# name -> (function(args) -> exit status, function adding its arguments to a parser, help)
BENCHMARKS = {
    "accuracy": (accuracy.accuracy, accuracy.add_arguments,
                 "every accuracy choice: error against mj_ray, wrong hits, speed"),
    "speed": (speed.speed, speed.add_arguments, "Mrays/s of the sensors against mj_multiRay on the same rays"),
    "effects": (effects.effects, effects.add_arguments, "cost of each sensor effect against the bare cast"),
    "latency": (latency.latency, latency.add_arguments,
                "fixed cost per call of small casts against MuJoCo's, and two threads against one"),
    "sensors": (sensors.sensors, sensors.add_arguments,
                "cost per step of sensors declared in the model against calling them by hand"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``bench <benchmark>`` to the ``raysensor`` command line."""
    parser = sub.add_parser("bench", help="benchmarks: what accuracy costs in time")
    benchmarks = parser.add_subparsers(dest="benchmark", required=True)
    for name, (_, add_arguments, help_text) in BENCHMARKS.items():
        add_arguments(benchmarks.add_parser(name, help=help_text))


def run(args: argparse.Namespace) -> int:
    """Run the benchmark ``args.benchmark``."""
    return BENCHMARKS[args.benchmark][0](args)
