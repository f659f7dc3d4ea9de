"""Evaluate a policy (or a no-learning baseline) on a folder of walks: results.json, a table, plots.

    python scripts/evaluate.py --policy expert --references walks/eval --episodes 3 --out out/eval/expert
    python scripts/evaluate.py --policy runs/bc/model.zip --references walks/eval --out out/eval/bc \\
        --compare out/eval/expert/results.json
    python scripts/evaluate.py --policy runs/bc/model.zip --references walks/eval --baselines \\
        --domain-randomization --push --out out/eval/bc_push

``--suite NAME`` (straight, turning, sideways, out_of_distribution, or all) evaluates on the
shipped suites instead of ``--references`` (``policies.suites``: fixed walks, never trained
on, planned once and cached). ``--policy`` is a PPO zip or a baseline (``expert``,
``mpc_expert``, ``open_loop_pd``, ``stand_still``); ``--baselines`` evaluates the baselines too
(``expert``, ``open_loop_pd`` and ``stand_still`` beside a PPO policy, the other two beside a
baseline), and ``--mpc-expert`` the MPC expert too (``HRP2WalkEnv(expert="mpc")``: ~10 s per
walk to build, ~15× an ``expert`` episode), in the same run and on the same seeds.
Success = no fall, the walk's end reached, the final base within 5 cm and the final heading
within 10 degrees of the reference's final ones (``policies.evaluation``).

The robot is the policy's (its ``training_config["robot"]``; HRP-2's legs for a zip that names
none, such as ``policies/pretrained/hrp2walk.zip``), or ``--robot`` for a baseline
(``--policy expert --robot talos_legs``); walks planned for another robot are refused, and
``--suite`` plans the suites for the robot (the same gaits at its step width).

Writes ``OUT/results.json`` (the policy's: ``summary``, ``families``, ``walks``),
``OUT/baselines/NAME.json`` with ``--baselines``, ``OUT/results.md`` (one row per policy and
walk family: success count with its Wilson 95 % interval, survival, falls, final errors,
CoM RMS), ``OUT/per_walk.png`` and, with ``--video``, one MP4 per walk.

Each episode is written to ``OUT/episodes/`` (``OUT/baselines/NAME/`` for a baseline) as it
ends, with the run's settings. The same command run again resumes: finished episodes are read
back, not run again, and the results equal an uninterrupted run's; a folder of other settings
(another policy, condition, episode count, seed or set of walks) is refused. Ctrl-C keeps the
finished episodes, writes ``OUT/results.partial.json`` (``"partial": true``, episodes done
and planned) and exits with status 130.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import (EXIT_INTERRUPTED, ArgumentParser, existing_file, fail,  # noqa: E402
                  nonnegative_int, output_dir, positive_float, positive_int, walking_references)

from envs.robots import ROBOTS  # noqa: E402
from policies.evaluation import (BASELINES, CONTROLLERS, EpisodeStore, EvaluationInterrupted,  # noqa: E402
                                 PolicyFileError, SettingsMismatch, condition_name, evaluate,
                                 evaluation_robot, evaluation_settings, load_policy,
                                 load_references, markdown_table, plot_results, summary_line,
                                 write_json)
from policies.suites import SUITES, suite_references  # noqa: E402

PARTIAL = "results.partial.json"


def _name(text: str) -> str:
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(__doc__, prog=Path(__file__).name)
    parser.add_argument("--policy", required=True,
                        help=f"a PPO .zip (scripts/train.py's model.zip), or a baseline: "
                             f"{', '.join(CONTROLLERS)}")
    parser.add_argument("--robot", choices=sorted(ROBOTS), default=None,
                        help="the robot of a baseline --policy and of --suite's walks "
                             "(envs.robots); none: a policy file's own (its training_config), "
                             "else hrp2_legs; another than a policy file's is refused")
    parser.add_argument("--references", type=walking_references, default=None,
                        help="a folder of walking references (.npz, evaluated in sorted order) or "
                             "one .npz; or give --suite")
    parser.add_argument("--suite", action="append", default=[], choices=(*SUITES, "all"),
                        help="a shipped evaluation suite, or 'all' (repeatable): planned once, "
                             "cached (policies.suites); instead of --references")
    parser.add_argument("--episodes", type=positive_int, default=1,
                        help="episodes per walk, each from its own reset seed")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="reset seed of the first episode: episode e of walk w is reset "
                             "with SEED + 1000 w + e")
    parser.add_argument("--out", required=True, type=output_dir,
                        help="output folder (created at the first finished episode); the same "
                             "command with the same --out resumes an interrupted run")
    parser.add_argument("--video", action="store_true",
                        help="one MP4 per walk of the policy's first episode, in --out")
    parser.add_argument("--compare", type=existing_file, nargs="+", default=[], metavar="RESULTS",
                        help="results.json of earlier evaluate.py runs (e.g. the expert's) to put "
                             "in the table and the plot beside this run's; they are not run again")
    parser.add_argument("--threads", type=positive_int, default=1,
                        help="torch threads for a PPO policy (unused by the baselines)")
    parser.add_argument("--domain-randomization", action="store_true",
                        help="the env's domain randomisation at its default ranges (condition "
                             "'randomized')")
    parser.add_argument("--push", action="store_true",
                        help="random pushes (needs --domain-randomization: the condition "
                             "'randomized_push')")
    parser.add_argument("--push-force", type=positive_float, nargs=2, default=None,
                        metavar=("LOW", "HIGH"),
                        help="push magnitudes [N] instead of the default range "
                             "(envs.robustness.PushSettings.force, 50-150 N); needs --push. "
                             "150 250 is the condition randomized_hard_push; another range is "
                             "labelled 'randomized_push (LOW-HIGH N)'")
    parser.add_argument("--baselines", action="store_true",
                        help=f"also evaluate the baselines ({', '.join(BASELINES)}; not the one "
                             "given as --policy) on the same walks and seeds")
    parser.add_argument("--mpc-expert", action="store_true",
                        help="also evaluate the MPC expert (mpc_expert: the ID QP tracking the walk "
                             "re-planned at 10 Hz; slow) on the same walks and seeds")
    parser.add_argument("--family", type=_name, default=None,
                        help="name every walk's family (e.g. out_of_distribution); default: "
                             "straight/turning/sideways from each walk's gait, or the suite's name")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars and no table: only the summary lines and what "
                             "was written")
    return parser


def _check_compare(parser, paths: list[Path], robot: str) -> list[dict]:
    """The results of each --compare file, refused unless it is a finished evaluate.py run of
    ``robot`` (results that name none are HRP-2's)."""
    results = []
    for path in paths:
        try:
            r = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            parser.error(f"argument --compare: {path} is not JSON ({exc})")
        missing = [k for k in ("policy", "summary", "families", "walks")
                   if not isinstance(r, dict) or k not in r]
        if missing:
            parser.error(f"argument --compare: {path} is not a results.json of evaluate.py "
                         f"(it has no {', '.join(missing)})")
        if r.get("partial") or r["summary"] is None:
            parser.error(f"argument --compare: {path} holds the partial results of an "
                         "interrupted run; finish that run first")
        if r.get("robot", "hrp2_legs") != robot:
            parser.error(f"argument --compare: {path} evaluates {r.get('robot', 'hrp2_legs')}, "
                         f"this run {robot}")
        results.append(r)
    return results


_FLAGS = {"policy": "--policy", "policy_sha256": "--policy", "condition": "--domain-randomization/"
          "--push/--push-force", "env_kwargs": "--domain-randomization/--push/--push-force",
          "episodes": "--episodes", "seed": "--seed", "families": "--family", "video": "--video",
          "robot": "--robot/--policy"}
"""The flag that sets each key of policies.evaluation.evaluation_settings (the walks': --references
or --suite; the success criteria are no flag)."""


def _labelled(results: dict, label: str | None, push_force) -> dict:
    if label is not None:  # the condition with its non-default push range, in every table
        results["condition"] = label
        results["push_force_N"] = list(push_force)
    return results


def _episode_count(results: dict) -> tuple[int, int]:
    planned = len(results["walks"]) * results["episodes_per_walk"]
    if results.get("partial"):
        return results["episodes_done"], results["episodes_planned"]
    return planned, planned


def main(argv=None) -> dict:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.push and not args.domain_randomization:
        parser.error("argument --push: pushes are evaluated with --domain-randomization "
                     "(condition randomized_push)")
    if args.push_force is not None and not args.push:
        parser.error("argument --push-force: needs --push")
    if (args.references is None) == (not args.suite):
        parser.error("give --references or --suite (one of them)")
    condition = condition_name(args.domain_randomization, args.push, args.push_force)
    env_kwargs = label = None
    if condition is None:  # a push range no condition names: the default pushes' condition
        condition = "randomized_push"
        from envs.robustness import PushSettings
        try:
            env_kwargs = {"push": PushSettings(force=tuple(args.push_force))}
        except ValueError as exc:
            parser.error(f"argument --push-force: {exc}")
        label = f"{condition} ({args.push_force[0]:g}-{args.push_force[1]:g} N)"
    if args.references is not None and args.references.is_dir():
        references = sorted(args.references.glob("*.npz"))
    elif args.references is not None:
        references = [args.references]
    try:
        policy = load_policy(args.policy)  # a PPO zip: its format, then its robot's env's spaces
    except PolicyFileError as exc:
        parser.error(f"argument --policy: {exc}")
    try:
        robot = evaluation_robot(policy, args.robot)
    except ValueError as exc:
        parser.error(f"argument --robot: {exc}")
    others = _check_compare(parser, args.compare, robot)
    if policy.sha256 is not None:  # a policy file: torch is loaded
        import torch
        torch.set_num_threads(args.threads)

    out: Path = args.out
    out_existed = out.exists()
    plan: list[tuple[object, Path]] = [(policy, out / "episodes")]
    if args.baselines:
        plan += [(load_policy(name), out / "baselines" / name) for name in BASELINES
                 if name != args.policy]
    if args.mpc_expert and args.policy != "mpc_expert":
        plan.append((load_policy("mpc_expert"), out / "baselines" / "mpc_expert"))
    common = dict(episodes=args.episodes, seed=args.seed, condition=condition,
                  env_kwargs=env_kwargs, families=args.family, robot=robot)
    finished: list[dict] = []
    if args.suite:
        references = None  # planned (or read from the cache) below
    try:
        if args.suite:
            names = list(SUITES) if "all" in args.suite else list(dict.fromkeys(args.suite))
            paths_by_suite = {name: suite_references(name, progress=not args.quiet, robot=robot)
                              for name in names}
            references = [p for paths in paths_by_suite.values() for p in paths]
            if args.family is None:
                common["families"] = {str(p): name for name, paths in paths_by_suite.items()
                                      for p in paths}
        _check_walks_and_folders(parser, args, plan, policy, references, common)
        for controller, folder in plan:
            is_policy = controller is policy
            results = evaluate(controller, references, progress=not args.quiet,
                               video_dir=out if args.video and is_policy else None,
                               episode_dir=folder, **common)
            results = _labelled(results, label, args.push_force)
            write_json(out / "results.json" if is_policy
                       else out / "baselines" / f"{controller.name}.json", results)
            finished.append(results)
        written = _write_summaries(args, finished, others)
    except KeyboardInterrupt as exc:
        _interrupted(prog, exc, plan, finished, references, common, label, args, out_existed,
                     argv if argv is not None else sys.argv[1:])
    except ValueError as exc:  # an unreadable episode or settings file
        raise SystemExit(fail(prog, str(exc)))
    for r in finished:
        print(summary_line(r))
    episodes = sum(_episode_count(r)[0] for r in finished)
    print(f"wrote {', '.join(map(str, written))}; {episodes} episode files in {out / 'episodes'}"
          + (f" and {out / 'baselines'}/NAME/" if len(finished) > 1 else ""))
    return finished[0]


def _check_walks_and_folders(parser, args, plan, policy, references, common) -> None:
    """Before the first episode: every walk loads, and no episode folder in --out holds an
    evaluation of other settings (a resume never mixes two)."""
    from planner.reference import ReferenceFileError
    walks_flag = "--suite" if args.suite else "--references"
    try:
        load_references(references, common["robot"])
    except ReferenceFileError as exc:
        from policies.walks import walks_robot
        named = sorted({walks_robot(r) for r in references} - {None, common["robot"]})
        hint = ("" if not named else
                f" (walks of {', '.join(named)}; this evaluation walks {common['robot']}"
                + (": a baseline's robot is --robot's)" if policy.robot is None else ")"))
        parser.error(f"argument {walks_flag}: {exc}{hint}")
    for controller, folder in plan:
        settings = evaluation_settings(controller, references,
                                       video=args.video and controller is policy, **common)
        try:
            EpisodeStore(folder, settings)
        except SettingsMismatch as exc:
            flags = sorted({walks_flag if key == "walks" else _FLAGS[key]
                            for key in exc.differences if key == "walks" or key in _FLAGS})
            parser.error(f"{'argument ' + ', '.join(flags) + ': ' if flags else ''}{exc}; to "
                         f"resume it give that run's flags, or give another --out")


def _write_summaries(args, finished: list[dict], others: list[dict]) -> list[Path]:
    """results.md and per_walk.png of this run's results and the --compare ones; the paths of
    everything the run wrote (but the episode files)."""
    out: Path = args.out
    (out / PARTIAL).unlink(missing_ok=True)
    table = markdown_table(finished + others)
    table_path = out / "results.md"
    tmp = table_path.with_name(".results.md.tmp")
    tmp.write_text(table)
    tmp.replace(table_path)
    order = {name: i for i, name in enumerate(CONTROLLERS)}
    plot = plot_results(sorted(finished + others, key=lambda r: order.get(r["policy"], len(order))),
                        out / "per_walk.png")
    if not args.quiet:
        print(table)
    written = [out / "results.json"]
    written += [out / "baselines" / f"{r['policy']}.json" for r in finished[1:]]
    written += [table_path, plot]
    written += sorted(out.glob("*.mp4")) if args.video else []
    return written


def _interrupted(prog, exc, plan, finished, references, common, label, args, out_existed: bool,
                 argv: list[str]):
    """Ctrl-C: write what finished as results.partial.json, say so, exit 130. Where nothing
    finished, remove what this run created (no empty folder is left behind)."""
    out: Path = args.out
    parts = list(finished)
    if references is not None:
        if isinstance(exc, EvaluationInterrupted):
            parts.append(_labelled(exc.partial, label, args.push_force))
        for controller, folder in plan[len(parts):]:  # not started: what an earlier run left
            video = out if args.video and controller is plan[0][0] else None
            parts.append(_labelled(evaluate(controller, references, episode_dir=folder,
                                            video_dir=video, run_missing=False, **common),
                                   label, args.push_force))
    done = sum(_episode_count(r)[0] for r in parts)
    planned = sum(_episode_count(r)[1] for r in parts)
    if done == 0:
        for _, folder in plan:  # at most a settings file, written before the first episode
            if folder.is_dir() and not any(folder.glob("*__*.json")):
                shutil.rmtree(folder)
        if (out / "baselines").is_dir() and not any((out / "baselines").iterdir()):
            (out / "baselines").rmdir()
        if not out_existed and out.exists():
            shutil.rmtree(out)
        print(f"{prog}: interrupted before any episode finished; nothing kept", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED)
    partial = write_json(out / PARTIAL, {
        "partial": True, "episodes_done": done, "episodes_planned": planned,
        "command": shlex.join(["scripts/evaluate.py", *argv]), "results": parts})
    print(f"{prog}: interrupted: kept {done} of {planned} episodes in {out} (partial results "
          f"in {partial}); the same command resumes", file=sys.stderr)
    raise SystemExit(EXIT_INTERRUPTED)


if __name__ == "__main__":
    main()
