#!/usr/bin/env python3
"""Generate the MJCF model of a robot's legs, and a JSON file of its facts, from the URDF of
example-robot-data (the package Pinocchio's examples load their robots from).

    python scripts/make_robot_mjcf.py talos_legs          # writes the cache's talos_legs.xml, .json
    python scripts/make_robot_mjcf.py g1_legs --check     # exit 1 if the committed files differ

The robots (NAME) and what a generated file holds: ``envs.robots.from_urdf``'s docstring. A
shipped robot's files go to ``envs/assets``; Talos's to the cache (``envs.robots.cache_dir()``):
its URDF's licence allows no redistributed derivative, so none is written into the repository.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import EXIT_FAILED, EXIT_INTERRUPTED, ArgumentParser, fail, output_file  # noqa: E402

from envs.robots.from_urdf import (ASSETS, RECIPES, check_compiles, generate,  # noqa: E402,F401
                                   mesh_dir)
from envs.robots.from_urdf import _write_atomic  # noqa: E402

SCRIPT = "make_robot_mjcf.py"


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(__doc__)
    p.add_argument("name", choices=sorted(RECIPES), metavar="NAME",
                   help=f"the robot model to generate: {', '.join(sorted(RECIPES))}")
    p.add_argument("--out", type=output_file(".xml"), default=argparse.SUPPRESS, metavar="FILE.xml",
                   help="the MJCF file to write, its facts beside it (.json) "
                        "(default: envs/assets/NAME.xml)")
    p.add_argument("--check", action="store_true",
                   help="write nothing: exit 1 if the files at --out differ from the generated ones")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from envs.robots import ROBOTS, cache_dir
    shipped = ROBOTS[args.name].recipe is None
    xml_path = getattr(args, "out", None) or (
        ASSETS if shipped else cache_dir() / "robots") / f"{args.name}.xml"
    json_path = xml_path.with_suffix(".json")
    try:
        generated = generate(args.name)
        check_compiles(generated)
    except (ImportError, OSError, ValueError, KeyError) as exc:
        return fail(SCRIPT, f"cannot generate {args.name}: {exc}", EXIT_FAILED)
    except KeyboardInterrupt:
        return fail(SCRIPT, "interrupted; nothing written", EXIT_INTERRUPTED)
    if args.check:
        stale = [str(path) for path, text in ((xml_path, generated.xml), (json_path, generated.json))
                 if not path.is_file() or path.read_text(encoding="utf-8") != text]
        if stale:
            return fail(SCRIPT, f"{', '.join(stale)} differ from the generated {args.name} "
                                f"(rerun: python scripts/{SCRIPT} {args.name})", EXIT_FAILED)
        print(f"{xml_path} and {json_path} are up to date")
        return 0
    try:
        _write_atomic(xml_path, generated.xml)
        _write_atomic(json_path, generated.json)
    except KeyboardInterrupt:
        return fail(SCRIPT, f"interrupted; {xml_path} and {json_path} are each whole, old or new",
                    EXIT_INTERRUPTED)
    except OSError as exc:
        return fail(SCRIPT, f"cannot write {exc.filename}: {exc.strerror}", EXIT_FAILED)
    facts = generated.facts
    print(f"wrote {xml_path} and {json_path}: {len(facts['joint_names'])} joints, "
          f"{facts['total_mass']:.3f} kg, leg length {facts['leg_length']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
