"""The ``stewart-pin`` command line: one subcommand per capability.

This is the application layer at the top of the project: it may import every other
layer, and nothing in the library imports it.  Each subcommand lives in its own module
exposing ``main(argv: list[str]) -> int`` (built with ``tyro`` from a typed ``Args``
dataclass); modules are imported only when their subcommand runs, so ``stewart-pin view``
never pays for importing PyTorch.
"""

from __future__ import annotations

import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "report": (
        "stewart_pin.report",
        "cylinder ranges and peak actuator forces of the paper's two cases",
    ),
    "urdf": ("stewart_pin.urdf", "write the URDF of the open tree from the parameters"),
    "simulate": (
        "stewart_pin.simulate_cli",
        "run the coupled hydraulic simulator under a controller of the ladder",
    ),
    "train": ("rl.train", "train the DDPG-PID agent"),
    "evaluate": ("rl.evaluate", "deterministic rollout of a trained policy"),
    "compare": ("rl.compare", "the paper's PID vs DDPG-PID comparison with honest baselines"),
    "sweep": ("rl.sweep", "run an experiment spec (seeds x cases x plants x trajectories) on Ray"),
    "sweep-report": ("rl.sweep_report", "report.md with rliable statistics of a sweep"),
    "view": ("viz.cli", "meshcat viewer: live simulation, replay, HTML export"),
}


def _usage() -> str:
    width = max(len(n) for n in COMMANDS)
    lines = [
        "usage: stewart-pin [--version] COMMAND [options]"
        "   (stewart-pin COMMAND --help for its options)",
        "",
        "commands:",
    ]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] in ("-V", "--version"):
        from stewart_pin import __version__

        print(f"stewart-pin {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"stewart-pin: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    sys.argv[0] = f"stewart-pin {name}"  # so usage and error lines name the sub-command
    try:
        module = importlib.import_module(COMMANDS[name][0])
        return int(module.main(rest) or 0)
    except KeyboardInterrupt:  # Ctrl-C in a phase the command does not handle (imports, set-up)
        print(f"stewart-pin {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
