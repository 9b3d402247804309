"""The ``fin-env`` sub-commands: each parses nothing, calls library functions and prints their result.

``cmd_NAME(args)`` runs ``fin-env NAME`` on the parsed arguments (``fin_env.cli.parser``) and returns the exit
status. Library modules are imported inside each command, so a sub-command loads only what it uses.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from fin_env.cli.common import _membership, emit, json_safe, vehicle_arg
from fin_env.config import ConfigError, VehicleConfig, load_vehicle
from fin_env.envs import ENV_IDS, default_vehicle

__all__ = [
    "cmd_bench",
    "cmd_compile",
    "cmd_demo",
    "cmd_ekf",
    "cmd_evaluate",
    "cmd_export",
    "cmd_maneuver",
    "cmd_open_loop",
    "cmd_paper",
    "cmd_fit_gate",
    "cmd_reference_table",
    "cmd_replay",
    "cmd_robustness",
    "cmd_thrust_drag",
    "cmd_train",
    "cmd_tune",
]


def cmd_thrust_drag(args: argparse.Namespace) -> int:
    """Two-fin max-thrust set against hull drag over speed (the paper's Fig. 8)."""
    from fin_env.characterisation import thrust_drag_curve

    vehicle = vehicle_arg(args)
    curve = thrust_drag_curve(vehicle, drag_scale=args.drag_scale)
    result: dict[str, Any] = {"crossing_speed_mps": curve.crossing_speed_mps, "vehicle": vehicle.name}
    if args.out:
        from fin_env.rendering import plot_thrust_drag

        png = plot_thrust_drag(curve, Path(args.out) / "thrust_drag.png", f"{vehicle.name}: fin thrust vs hull drag")
        result["figure"] = str(png)
    emit(args, result, f"thrust = drag ({vehicle.name}, drag scale {args.drag_scale})")
    return 0


def _fin_memberships(args: argparse.Namespace, vehicle: VehicleConfig) -> dict[str, float]:
    """Per-fin thrust memberships from --left-thrust/--right-thrust (every fin on that side) and --thrust FIN=V."""
    names = vehicle.fin_model.fin_names
    values: dict[str, float] = {}
    for side in ("left", "right"):
        value = getattr(args, f"{side}_thrust")
        if value is not None:
            for name in names:
                if name == side or name.endswith(f"_{side}"):
                    values[name] = value
    for item in args.thrust or []:
        name, _, text = item.partition("=")
        if name not in names:
            raise ConfigError(f"--thrust {item}: unknown fin {name!r}; vehicle {vehicle.name} has {list(names)}")
        values[name] = _membership(text)
    return values


def cmd_open_loop(args: argparse.Namespace) -> int:
    """Fixed memberships from hover, no sensors or controller: the straight-line speed metrics."""
    from fin_env.characterisation import open_loop_run, straight_speed_metrics

    vehicle = vehicle_arg(args)
    traj = open_loop_run(vehicle, _fin_memberships(args, vehicle), args.duration, drag_scale=args.drag_scale)
    result: dict[str, Any] = straight_speed_metrics(traj)
    if args.out:
        from fin_env.rendering import plot_trajectory

        out = Path(args.out)
        traj.to_csv(out / "open_loop.csv")
        plot_trajectory(traj, out / "open_loop.png", f"{vehicle.name} open loop, drag × {args.drag_scale}")
        result["csv"] = str(out / "open_loop.csv")
        result["figure"] = str(out / "open_loop.png")
    emit(args, result, f"open loop from hover ({vehicle.name}, {args.duration:g} s, drag × {args.drag_scale})")
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    """Compile the kernels the envs, vector envs, controller and paper table use into fin_env/_prebuilt (AOT)."""
    from agents.prebuild import WORKLOADS, prebuild

    say = None if args.json else (lambda what: print(f"  {what}", file=sys.stderr, flush=True))
    if say is not None:
        say(f"compiling the {', '.join(WORKLOADS)} workloads, {args.jobs} at a time (2-3 minutes on 2 cores) ...")
    try:
        built = prebuild(jobs=args.jobs, progress=say)
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    emit(args, built, "machine code compiled ahead of time (every new numba cache of this tree starts from it)")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Speed of the envs against Pendulum-v1 and PPO on both; --plant times the plant alone, --mpc the MPC solve."""
    from fin_env.bench import bench_envs, bench_plant

    if (args.plant or args.mpc) and (args.runs or 1) > 1:
        print("error: --runs applies to the env bench, not to --plant or --mpc (use --repeats)", file=sys.stderr)
        return 2
    if args.plant and args.mpc:
        print("error: --plant and --mpc time different things: pass one", file=sys.stderr)
        return 2
    runs = args.runs if args.runs is not None else (3 if args.cold else 1)
    if args.against is not None:
        return _bench_against(args, runs)
    if args.cold:
        if args.plant or args.mpc:
            print("error: --cold times the cold start of the envs, not --plant or --mpc: pass one", file=sys.stderr)
            return 2
        from fin_env.coldstart import bench_cold

        say = None if args.json else (lambda what: print(f"  {what} ...", file=sys.stderr, flush=True))
        try:
            cold = bench_cold(runs, paper=not args.no_paper, progress=say, prebuilt=not args.no_prebuilt)
        except RuntimeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        start = "prebuilt machine code" if cold["prebuilt"] else "nothing prebuilt: every function compiled"
        emit(args, cold, f"cold start from an empty numba cache, {start} (medians of {runs} fresh processes)")
        return 0
    if args.mpc:
        from baselines.mpc_bench import bench_mpc

        say = None if args.json else (lambda what: print(f"  timing {what} ...", file=sys.stderr, flush=True))
        timing = bench_mpc(args.env, repeats=args.repeats, progress=say)
        emit(args, timing, f"MPC solve time ({timing['variant']}, medians of {args.repeats} runs)")
        return 0
    if args.plant:
        vehicle = vehicle_arg(args)
        result: dict[str, Any] = bench_plant(vehicle, cycles=args.cycles, repeats=args.repeats)
        emit(args, result, f"plant speed ({vehicle.name}, median of {args.repeats} runs of {args.cycles} cycles)")
        return 0
    progress = None if args.json else (lambda what: print(f"  timing {what} ...", file=sys.stderr, flush=True))
    if runs > 1:
        from fin_env.bench import bench_runs

        forwarded = ["--env", args.env, "--repeats", str(args.repeats), "--ppo-n-envs", str(args.ppo_n_envs)]
        try:
            result = bench_runs(runs, forwarded, progress=progress)
        except RuntimeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        if not args.json:
            result = {k: v for k, v in result.items() if k != "runs"}
        emit(args, result, f"env speed ({args.env}): medians of {runs} runs, each in its own process")
        return 0
    result = bench_envs(args.env, repeats=args.repeats, progress=progress, ppo_n_envs=args.ppo_n_envs)
    emit(
        args,
        result,
        f"env speed ({args.env}, medians of {args.repeats} runs; PPO {result['ppo_steps']} steps, "
        f"n_envs {result['ppo_n_envs']})",
    )
    return 0


def _bench_against(args: argparse.Namespace, runs: int) -> int:
    """``fin-env bench --against TREE``: this tree's envs against another tree's, alternated (``bench_against``)."""
    from fin_env.bench_against import bench_against

    if args.plant or args.mpc or args.cold or runs > 1:
        print("error: --against times the envs of two trees in one run: drop --plant, --mpc, --cold and --runs",
              file=sys.stderr)  # fmt: skip
        return 2
    say = None if args.json else (lambda what: print(f"  {what} ...", file=sys.stderr, flush=True))
    try:
        result = bench_against(
            args.against,
            env_id=args.env,
            pairs=args.pairs,
            sessions=args.sessions,
            ppo_n_envs=args.ppo_n_envs,
            progress=say,
        )
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, ValueError) else 1
    if not args.json:
        result = {k: v for k, v in result.items() if not k.endswith("_ratios")}
    title = f"this tree over {result['against']}: medians of {args.pairs} alternated pairs in {args.sessions} sessions"
    emit(args, result, title)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: the paper's acceptance table, then the controller against the bundled PPO (fin thrust loss)."""
    from agents.paper import paper_table, write_report
    from agents.policies import bundled_policies
    from agents.robustness import load_robustness_config, run_robustness
    from fin_env.characterisation import thrust_drag_curve
    from fin_env.rendering import plot_thrust_drag

    out = Path(args.out)
    say = print if not args.quiet else (lambda *a, **k: None)
    say("fin-env demo 1/3: the paper's acceptance table (model §8), sensors and EKF in the loop", file=sys.stderr)
    rows, runs = paper_table(seed=0, progress=lambda key: say(f"  running {key} ...", file=sys.stderr))
    report = write_report(rows, runs, out)
    plot_thrust_drag(thrust_drag_curve(load_vehicle("two_fin")), out / "thrust_drag.png")
    for r in rows:
        print(f"  {r.id:>2}  {'PASS' if r.passed else 'FAIL'}  {r.name:<44} {r.value:8.3f}   band {r.band}")
    print(f"{sum(r.passed for r in rows)} of {len(rows)} targets pass; report: {report.resolve()}")
    tasks = [
        t
        for t, name in (("FinUUV-Straight-v0", "ppo-straight"), ("FinUUV-Turn-v0", "ppo-turn"))
        if name in bundled_policies()
    ]
    if not tasks:
        print("no bundled PPO policy installed: skipping the controller-vs-RL sweep", file=sys.stderr)
        return 0
    if "ppo-straight" in bundled_policies() and not args.no_video:
        say("fin-env demo 2/3: a video of the controller and the bundled PPO, left fin at 0.3 thrust", file=sys.stderr)
        _demo_video(out, report, progress=not args.quiet)
    say("fin-env demo 3/3: membership controller vs bundled PPO, left-fin thrust 1.0 → 0.2", file=sys.stderr)
    config = load_robustness_config(
        None,
        policies=["membership", "ppo-{task}"],
        tasks=tasks,
        episodes=args.episodes,
        degradations=[d.model_dump() for d in load_robustness_config(None).degradations[:1]],
    )
    result = run_robustness(config, out / "robustness", jobs=args.jobs, progress=not args.quiet)
    print(
        f"controller vs RL: {result['rows']} episodes in {result['wall_time_s']:.0f} s; report: "
        f"{Path(result['report']).resolve()}"
    )
    return 0


def _demo_video(out: Path, report: Path, progress: bool) -> None:
    """The demo's side-by-side video (membership | ppo-straight, left fin at η = 0.3), linked from ``report``."""
    from agents.side_by_side import link_video, side_by_side_video

    weak = {"degradation": [{"kind": "fin_efficiency", "fin": "left", "efficiency": 0.3}]}
    policies = ["membership", "ppo-straight"]
    try:
        video = side_by_side_video(
            out / "controller_vs_ppo.mp4", "FinUUV-Straight-v0", policies, weak, seed=0, progress=progress
        )
    except ConfigError as exc:  # imageio / imageio-ffmpeg not installed: the rest of the demo still runs
        print(f"  skipping the video: {exc}", file=sys.stderr)
        return
    caption = (
        "FinUUV-Straight-v0, seed 0, the left fin at 0.3 of its thrust: the membership controller (left) and the "
        "bundled PPO (right) fly the same episode; one frame per fin cycle, in simulated time."
    )
    link_video(report, video, "Video: controller vs bundled PPO with a weak left fin", caption)
    print(f"video: {video.resolve()}")


def cmd_ekf(args: argparse.Namespace) -> int:
    """Sensors, attitude EKF, gyro-only integration and dead reckoning on a scripted pitch/roll run (Fig. 5)."""
    from fin_env.config import EKFConfig, InsConfig
    from fin_env.sensing.experiment import plot_ins_run, run_ins_experiment

    if args.seed < 0:
        raise ValueError(f"--seed {args.seed}: must be ≥ 0")
    vehicle = vehicle_arg(args)
    ins = InsConfig(ekf=EKFConfig(policy=args.policy, mode=args.mode))
    run = run_ins_experiment(vehicle, ins, duration_s=args.duration, seed=args.seed)
    result: dict[str, Any] = dict(run.metrics)
    result.update(vehicle=vehicle.name, seed=args.seed, ekf_policy=args.policy, ekf_mode=args.mode)
    title = f"{vehicle.name}: attitude EKF vs gyro integration ({args.policy} Q/R, {args.mode}, seed {args.seed})"
    if args.out:
        out = Path(args.out)
        result["csv"] = str(run.to_csv(out / "ekf.csv"))
        result["figure"] = str(plot_ins_run(run, out / "ekf.png", title))
    emit(args, result, title)
    return 0


def cmd_maneuver(args: argparse.Namespace) -> int:
    """A paper maneuver closed loop with sensors and the EKF, flown by the membership controller."""
    from agents.maneuvers import MANEUVERS, run_maneuver
    from fin_env.degradation import parse_fin_efficiency_shorthand

    spec = MANEUVERS[args.name]
    vehicle = load_vehicle(args.vehicle or spec.vehicle)
    items = parse_fin_efficiency_shorthand(args.degrade or [], vehicle.fin_model.fin_names)
    result_run = run_maneuver(
        args.name,
        vehicle=vehicle,
        degradation=[item.model_dump() for item in items],
        drag_scale=args.drag_scale,
        seed=args.seed,
        obs_mode="truth" if args.truth else "ekf",
        duration_s=args.duration,
    )
    result: dict[str, Any] = dict(result_run.metrics)
    result.update(maneuver=args.name, vehicle=vehicle.name, seed=args.seed)
    if args.out:
        from fin_env.rendering import plot_trajectory

        out = Path(args.out)
        result_run.trajectory.to_csv(out / f"{args.name}.csv")
        plot_trajectory(result_run.trajectory, out / f"{args.name}.png", f"{args.name} ({vehicle.name})")
        result["csv"], result["figure"] = str(out / f"{args.name}.csv"), str(out / f"{args.name}.png")
    emit(args, result, f"maneuver {args.name} ({vehicle.name}): {spec.description}")
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    """Every acceptance target of the paper (docs/model.md §8), closed loop, with bands and verdicts."""
    from agents.paper import paper_table, write_report

    progress = None if args.json else (lambda key: print(f"  running {key} ...", file=sys.stderr))
    rows, runs = paper_table(seed=args.seed, progress=progress)
    result: dict[str, Any] = {
        "targets": [r.as_dict() for r in rows],
        "passed": sum(r.passed for r in rows),
        "total": len(rows),
    }
    if args.out:
        result["report"] = str(write_report(rows, runs, Path(args.out)))
    if args.json:
        print(json.dumps(json_safe(result)))
        return 0
    for r in rows:
        print(f"  {r.id:>2}  {'PASS' if r.passed else 'FAIL'}  {r.name:<44} {r.value:8.3f}   band {r.band}")
    print(
        f"{result['passed']} of {result['total']} targets pass" + (f"; report: {result['report']}" if args.out else "")
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Seeded episodes of a policy on one environment through SB3's evaluate_policy."""
    import gymnasium as gym

    from agents.evaluation import evaluate
    from fin_env.degradation import parse_fin_efficiency_shorthand

    if args.env not in gym.registry:
        raise ConfigError(f"unknown environment {args.env!r}: use one of {list(ENV_IDS)}")
    degradation = None
    if args.degrade:
        vehicle = load_vehicle(args.vehicle or default_vehicle(args.env))
        degradation = [
            i.model_dump() for i in parse_fin_efficiency_shorthand(args.degrade, vehicle.fin_model.fin_names)
        ]
    env_kwargs = {"vehicle": args.vehicle} if args.vehicle else {}
    result = evaluate(
        args.policy,
        args.env,
        episodes=args.episodes,
        seed=args.seed,
        degradation=degradation,
        env_kwargs=env_kwargs,
        record_dir=args.record,
    )
    result.update(policy=args.policy, env=args.env, seed=args.seed)
    if not args.json:
        result = {k: v for k, v in result.items() if not isinstance(v, list)}
    emit(args, result, f"{args.policy} on {args.env}, {args.episodes} episodes from seed {args.seed}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Export a policy to ONNX and dependency-free C (float32, int8), check it against torch, measure its footprint."""
    from agents.export.report import export_policy

    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    if args.verify is not None and args.quantize != "int8":
        raise ConfigError("--verify compares the int8 export too: add --quantize int8")
    result = export_policy(args.policy, Path(args.out), formats, quantize=args.quantize, target=args.target)
    if args.verify is not None:
        from agents.export.verify import verify_export

        if result.get("network") is None or not {"onnx", "c"} <= set(formats):
            raise ConfigError("--verify needs a policy with a network and --format onnx,c")
        result["verify"] = verify_export(args.policy, Path(args.out), result["env_id"], episodes=args.verify)
    if args.json:
        print(json.dumps(json_safe(result)))
        return 0
    avr = result.pop("avr", None)
    files = result.pop("files")
    verify = result.pop("verify", None)
    emit(args, result, f"export of {args.policy} to {args.out}")
    for name, value in (avr or {}).items():
        print(f"  avr.{name}  {value:.4f}" if isinstance(value, float) else f"  avr.{name}  {value}")
    for path in files:
        print(f"  wrote {path}")
    if verify is not None:
        print(json.dumps(json_safe(verify), indent=2))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    """Fly a recorded episode again from its seed and actions; confirm it bit for bit or name the first difference."""
    from fin_env.envs.replay import replay_recording

    result = replay_recording(args.file, video=args.video, progress=args.video is not None and not args.json)
    if args.json:
        print(json.dumps(json_safe({**result.as_dict(), **({"video": args.video} if args.video else {})})))
    elif result.difference is None:
        print(f"{args.file}: {result.steps} steps replayed bit for bit")
    else:
        print(f"{args.file}: differs at {result.difference}")
    return 0 if result.match else 1


def cmd_train(args: argparse.Namespace) -> int:
    """Train PPO or SAC with rl-zoo3's flags, config format and log layout."""
    from agents.train import train

    result = train(
        args.algo,
        args.env,
        n_timesteps=args.n_timesteps,
        seed=args.seed,
        log_folder=args.log_folder,
        tensorboard_log=args.tensorboard_log,
        progress=args.progress,
        resume=args.resume,
        conf_file=args.conf_file,
        eval_freq=args.eval_freq,
        save_freq=args.save_freq,
        verbose=args.verbose,
        vec_env=args.vec_env,
    )
    emit(args, result.model_dump(), f"trained {args.algo} on {args.env}")
    return 0


def cmd_fit_gate(args: argparse.Namespace) -> int:
    """Fit a fault gate on controller-flown episodes (configs/gate.yml); with --policy, the policy loads with it."""
    from agents.gate import run_fit_gate

    result = run_fit_gate(
        args.env,
        seed=args.seed,
        conf_file=args.conf_file,
        out=args.out,
        policy=args.policy,
        episodes=args.episodes,
        held_out=args.held_out,
        progress=None if args.json else print,
    )
    emit(args, result, f"fault gate for {args.env}: {result['gate']}")
    return 0


def cmd_reference_table(args: argparse.Namespace) -> int:
    """Train (or reuse) every task × training seed with the shipped recipe; table with 95 % CIs and learning curves."""
    from agents.reference_table import run_reference_table

    result = run_reference_table(
        args.algo,
        args.env or list(ENV_IDS),
        seeds=args.seeds,
        n_timesteps=args.n_timesteps,
        log_folder=args.log_folder,
        out=args.out,
        episodes=args.episodes,
        conf_file=args.conf_file,
        progress=args.progress,
        eval_freq=args.eval_freq,
        grid=args.grid,
        grid_config=args.grid_config,
        grid_episodes=args.grid_episodes,
        jobs=args.jobs,
        curves=args.curves,
        curve_every=args.curve_every,
        curve_episodes=args.curve_episodes,
        curve_faults=args.curve_faults,
    )
    emit(args, result, f"{args.algo} reference table: {result['table']}")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    """Policies against degradations × severities × tasks, seeded episodes per cell: CSV, report with CIs, plots."""
    from agents.robustness import load_robustness_config, run_robustness

    policies = [p.strip() for p in args.policies.split(",") if p.strip()] if args.policies else None
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()] if args.tasks else None
    config = load_robustness_config(args.config, policies=policies, episodes=args.episodes, tasks=tasks)
    result = run_robustness(
        config,
        Path(args.out),
        jobs=args.jobs,
        progress=not args.json,
        backend=args.backend,
        address=args.address,
        record_dir=args.record,
        resume=args.resume,
    )
    title = f"robustness: {result['rows']} episodes in {result['cells']} cells, {result['wall_time_s']:.1f} s"
    if result["resumed_cells"]:
        title += f" ({result['resumed_cells']} cells from checkpoints)"
    emit(args, result, title)
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    """Hyperparameter search for PPO (Optuna, or Ray Tune with its Optuna searcher), early stopping of bad trials."""
    from agents.tune import load_tune_settings, tune

    settings = load_tune_settings(
        algo=args.algo,
        env_id=args.env,
        trials=args.trials,
        steps_per_trial=args.n_timesteps,
        evaluations=args.evaluations,
        eval_episodes=args.eval_episodes,
        seed=args.seed,
        backend=args.backend,
        address=args.address,
        cpus_per_trial=args.cpus_per_trial,
        conf_file=args.conf_file,
    )
    result = tune(settings, Path(args.out))
    title = f"tune {args.algo} on {args.env} ({args.backend}): best of {result['trials']} trials -> {result['config']}"
    emit(args, result, title)
    return 0
