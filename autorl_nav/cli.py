"""The `autorl-nav` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _cmd_demo(args: argparse.Namespace) -> int:
    """Run the quick-start demo and print its summary."""
    from autorl_nav.demo import run_demo

    summary = run_demo(args.map, args.task, args.episodes, args.seed, Path(args.out))
    print(f"{'policy':<18}{'success':>9}{'collision':>11}{'timeout':>9}{'return':>9}")
    for name, s in summary["policies"].items():
        print(f"{name:<18}{s['success']:>9.2f}{s['collision']:>11.2f}{s['timeout']:>9.2f}{s['mean_return']:>9.2f}")
    print("figures:", ", ".join(summary["figures"]))
    return 0


def _cmd_maps(args: argparse.Namespace) -> int:
    """List the bundled maps with their size and free area."""
    from autorl_nav.sim.maps import bundled_map_names, load_map

    print(f"{'name':<18}{'size [m]':>16}{'res [m]':>9}{'free [m2]':>11}")
    for name in bundled_map_names():
        m = load_map(name)
        free = (~m.occupied).sum() * m.resolution**2
        print(f"{name:<18}{m.width_m:>7.1f} x {m.height_m:<6.1f}{m.resolution:>9.3f}{free:>11.0f}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    """Write one rendered frame of a freshly reset environment."""
    import gymnasium as gym
    from PIL import Image

    import autorl_nav  # noqa: F401

    env = gym.make("autorl_nav/P2P-v0" if args.task == "p2p" else "autorl_nav/PF-v0", map=args.map,
                   render_mode="rgb_array")
    env.reset(seed=args.seed)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(env.render()).save(out)
    print(json.dumps({"frame": str(out)}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="autorl-nav", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="random vs straight-to-goal policy in a building, with a trajectory picture")
    demo.add_argument("--map", default="train_gdc3_wing", help="bundled map name or ROS map YAML path")
    demo.add_argument("--task", choices=("p2p", "pf"), default="p2p")
    demo.add_argument("--episodes", type=int, default=6)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--out", default="demo_out", help="output directory")
    demo.set_defaults(fn=_cmd_demo)
    maps = sub.add_parser("maps", help="list the bundled maps")
    maps.set_defaults(fn=_cmd_maps)
    render = sub.add_parser("render", help="write a rendered frame of an environment to a PNG")
    render.add_argument("--map", default="train_gdc3_wing", help="bundled map name or ROS map YAML path")
    render.add_argument("--task", choices=("p2p", "pf"), default="p2p")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--out", default="frame.png")
    render.set_defaults(fn=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse, run, and turn known input errors into a message and exit code 2."""
    args = build_parser().parse_args(argv)
    if getattr(args, "episodes", 1) < 1:
        print("autorl-nav: error: --episodes must be >= 1", file=sys.stderr)
        return 2
    from autorl_nav.sim.maps import MapError

    try:
        return args.fn(args)
    except (MapError, ValueError) as err:
        print(f"autorl-nav: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
