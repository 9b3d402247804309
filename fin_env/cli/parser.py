"""The ``fin-env`` argument parser: one sub-parser per sub-command of ``fin_env.cli.commands``."""

from __future__ import annotations

import argparse
from collections.abc import Callable

from fin_env import __version__
from fin_env.cli.commands import (
    cmd_bench,
    cmd_compile,
    cmd_demo,
    cmd_ekf,
    cmd_evaluate,
    cmd_export,
    cmd_fit_gate,
    cmd_maneuver,
    cmd_open_loop,
    cmd_paper,
    cmd_reference_table,
    cmd_replay,
    cmd_robustness,
    cmd_thrust_drag,
    cmd_train,
    cmd_tune,
)
from fin_env.cli.common import _membership, _positive_float, _positive_int, add_common
from fin_env.envs import ENV_IDS

__all__ = ["DESCRIPTION", "TRAIN_ALGOS", "build_parser"]

DESCRIPTION = "The ``fin-env`` command: thin argparse dispatch onto library functions."
# the algorithms of `train` and `reference-table`, rl-zoo3's names (agents.train.ALGOS; a test holds the two equal)
TRAIN_ALGOS = ("ppo", "sac", "ppo_lstm")


def build_parser() -> argparse.ArgumentParser:
    """The full ``fin-env`` argument parser."""
    parser = argparse.ArgumentParser(prog="fin-env", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"fin-env {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    commands: dict[str, tuple[Callable[[argparse.Namespace], int], str]] = {
        "thrust-drag": (cmd_thrust_drag, "fin thrust vs hull drag and their crossing speed (Fig. 8)"),
        "open-loop": (cmd_open_loop, "fixed fin memberships from hover: speed metrics"),
        "bench": (cmd_bench, "speed of the simulator"),
        "compile": (cmd_compile, "compile the kernels ahead of time into the package (make install runs it)"),
        "maneuver": (cmd_maneuver, "a paper maneuver closed loop (straight, yaw, climb, hover)"),
        "paper": (cmd_paper, "the paper's acceptance table (§8), every target with its band"),
        "evaluate": (cmd_evaluate, "evaluate a policy (membership, random, a trained model) on an environment"),
        "export": (cmd_export, "export a policy to ONNX and C (float32, int8) for the vehicle; footprint, --target"),
        "replay": (cmd_replay, "replay a recorded episode (evaluate --record), check it bit for bit; --video"),
        "train": (cmd_train, "train PPO or SAC (rl-zoo3 flags, configs/<algo>.yml, logs/<algo>/<env>_<n>/)"),
        "robustness": (cmd_robustness, "benchmark policies over degradations × severities × tasks (CSV, report)"),
        "reference-table": (cmd_reference_table, "the training recipe over 3 seeds per task: table with CIs, curves"),
        "fit-gate": (cmd_fit_gate, "fit a fault gate: the residual acts only once it sees a fin fault"),
        "tune": (cmd_tune, "hyperparameter search for PPO (Optuna or Ray Tune); writes a train -conf YAML"),
        "demo": (cmd_demo, "the main job: the paper table, then controller vs bundled PPO over fin thrust loss"),
        "ekf": (cmd_ekf, "INS run: attitude EKF vs gyro integration (Fig. 5) and dead reckoning"),
    }
    parsers = {}
    for name, (func, help_text) in commands.items():
        p = sub.add_parser(name, help=help_text, description=func.__doc__)
        p.set_defaults(func=func)
        parsers[name] = p
    p = parsers["thrust-drag"]
    add_common(p)
    p.add_argument("--drag-scale", type=_positive_float, default=1.0, help="multiply hull drag (default 1)")
    p = parsers["open-loop"]
    add_common(p)
    p.add_argument("--left-thrust", type=_membership, help="thrust membership of the left fin(s), in [-1, 1]")
    p.add_argument("--right-thrust", type=_membership, help="thrust membership of the right fin(s), in [-1, 1]")
    p.add_argument("--thrust", action="append", metavar="FIN=VALUE", help="thrust membership of one named fin")
    p.add_argument("--duration", type=_positive_float, default=15.0, help="simulated seconds (default 15)")
    p.add_argument("--drag-scale", type=_positive_float, default=1.0, help="multiply hull drag (default 1)")
    p = parsers["bench"]
    add_common(p, out=False)
    p.add_argument("--plant", action="store_true", help="time the plant alone (one fin cycle of RK4 substeps)")
    p.add_argument(
        "--mpc", action="store_true", help="time the model-predictive reference's solve on every task (mpc_solve_s)"
    )
    p.add_argument("--cycles", type=int, default=2000, help="fin cycles per timed run (default 2000)")
    p.add_argument("--repeats", type=int, default=3, help="timed runs; the median is reported (default 3)")
    p.add_argument("--env", default="FinUUV-Straight-v0", help="FinUUV ID to time (default FinUUV-Straight-v0)")
    p.add_argument(
        "--ppo-n-envs",
        type=_positive_int,
        default=8,
        help="envs of both PPO runs (default 8, the shipped configs' n_envs)",
    )
    p.add_argument(
        "--runs",
        type=_positive_int,
        default=None,
        help="whole bench runs, each in its own process; > 1 reports every run, the medians and the targets "
        "(default 1; with --cold, 3)",
    )
    p.add_argument(
        "--cold",
        action="store_true",
        help="time the cold start (fresh processes, empty numba cache; medians of --runs, default 3) and compiles",
    )
    p.add_argument(
        "--against",
        metavar="TREE",
        default=None,
        help="time this tree's vector env (1 024 envs), single env and PPO against another fin-env source tree's "
        "(e.g. a git worktree of the commit before), the two alternated in pairs of short blocks",
    )
    p.add_argument("--pairs", type=_positive_int, default=60, help="with --against: alternated pairs (default 60)")
    p.add_argument(
        "--sessions",
        type=_positive_int,
        default=4,
        help="with --against: fresh worker interpreters this many times, the pairs split over them (default 4)",
    )
    p.add_argument("--no-paper", action="store_true", help="with --cold: skip the paper table's cold start")
    p.add_argument(
        "--no-prebuilt",
        action="store_true",
        help="with --cold: do not seed the new caches from `fin-env compile`'s machine code (compile from nothing)",
    )
    p = parsers["compile"]
    p.add_argument("--jobs", type=_positive_int, default=2, help="workloads compiled at once (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["maneuver"]
    p.add_argument("name", choices=["straight", "yaw", "climb", "hover"], help="the maneuver")
    p.add_argument("--vehicle", default=None, help="vehicle (default: the maneuver's own; two_fin, four_fin or a YAML)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--out", metavar="DIR", help="write the trajectory CSV and the figure PNG here")
    p.add_argument("--degrade", action="append", metavar="FIN=EFFICIENCY", help="thrust efficiency of a fin, in [0, 1]")
    p.add_argument("--drag-scale", type=_positive_float, default=1.0, help="multiply hull drag (default 1)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--duration", type=_positive_float, default=None, help="override the maneuver's duration (s)")
    p.add_argument("--truth", action="store_true", help="let the controller read the true state instead of the INS")
    p = parsers["paper"]
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--out", metavar="DIR", help="write a Markdown report with every figure here")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p = parsers["evaluate"]
    p.add_argument(
        "--policy",
        default="membership",
        help="membership, random, mpc, mpc-oracle, a bundled policy, a model .zip, an exported model.onnx or C dir",
    )
    p.add_argument("--env", default="FinUUV-Straight-v0", help=f"environment ID {list(ENV_IDS)}")
    p.add_argument("--episodes", type=int, default=20, help="seeded episodes (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--vehicle", default=None, help="override the environment's vehicle")
    p.add_argument("--degrade", action="append", metavar="FIN=EFFICIENCY", help="thrust efficiency of a fin, in [0, 1]")
    p.add_argument("--record", metavar="DIR", default=None, help="save every episode flown to DIR (fin-env replay)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["export"]
    p.add_argument("--policy", required=True, help="membership, a bundled policy or a model .zip (as evaluate takes)")
    p.add_argument("--format", default="onnx,c", help="comma-separated: onnx, c (default onnx,c)")
    p.add_argument("--out", required=True, metavar="DIR", help="the export directory")
    p.add_argument("--quantize", default=None, help="int8: also write the int8 C variant (fin_policy_q8.{h,c})")
    p.add_argument(
        "--target", default=None, help="atmega2560: cross-compile the int8 export, size it, time it in simavr"
    )
    p.add_argument(
        "--verify", type=_positive_int, default=None, metavar="N", help="N seeded episodes, nominal and left fin 0.4"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["replay"]
    p.add_argument("file", metavar="FILE", help="a recorded episode (.npz, from evaluate --record)")
    p.add_argument("--video", metavar="OUT", default=None, help="also write the replay as OUT.mp4 or OUT.gif")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a line")
    p = parsers["train"]
    p.add_argument(
        "--algo", required=True, choices=TRAIN_ALGOS, help="RL algorithm (ppo_lstm: sb3-contrib RecurrentPPO)"
    )
    p.add_argument("--env", required=True, help=f"environment ID {list(ENV_IDS)}")
    p.add_argument("-n", "--n-timesteps", type=int, default=None, help="override the config's n_timesteps")
    p.add_argument("--seed", type=int, default=0, help="training seed, in [0, 1 000 000) (default 0)")
    p.add_argument("-f", "--log-folder", default="logs", help="log folder (default logs)")
    p.add_argument("-tb", "--tensorboard-log", default=None, help="TensorBoard log dir")
    p.add_argument("-P", "--progress", action="store_true", help="show SB3's progress bar")
    p.add_argument("--resume", action="store_true", help="continue the newest run from its last checkpoint")
    p.add_argument(
        "--vec-env",
        choices=["auto", "dummy", "native"],
        default="auto",
        help="native: the batched vector env (one process); dummy: SB3 DummyVecEnv; auto: native where it exists",
    )
    p.add_argument("-conf", "--conf-file", default=None, help="hyperparameter YAML (default configs/<algo>.yml)")
    p.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N steps (default 10 000)")
    p.add_argument("--save-freq", type=int, default=10_000, help="checkpoint every N steps (default 10 000)")
    p.add_argument("--verbose", type=int, default=0, help="SB3 verbosity")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["robustness"]
    p.add_argument("--config", default=None, help="grid YAML (default: the shipped configs/robustness.yaml)")
    p.add_argument(
        "--policies", default=None, help="comma-separated: membership,random,mpc,mpc-oracle,ppo-straight,PATH.zip"
    )
    p.add_argument("--tasks", default=None, help="comma-separated env IDs: run the grid on these only")
    p.add_argument("--record", metavar="DIR", default=None, help="save every episode flown to DIR (fin-env replay)")
    p.add_argument("--out", default="fin-env-robustness", metavar="DIR", help="output folder (fin-env-robustness)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes over cells; 1 runs in-process (default 1)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per cell and policy (default: the config's)")
    p.add_argument(
        "--backend", default="local", choices=["local", "ray"], help="local processes or Ray tasks (fin-env[ray])"
    )
    p.add_argument("--address", default=None, help="Ray cluster to join (auto, HOST:6379, ray://HOST:10001)")
    p.add_argument("--resume", action="store_true", help="reuse the cells a stopped run of this grid left in OUT/cells")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["reference-table"]
    p.add_argument("--algo", default="ppo", choices=TRAIN_ALGOS, help="RL algorithm (default ppo)")
    p.add_argument("--env", action="append", help=f"environment ID, repeatable (default: all of {list(ENV_IDS)})")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    p.add_argument("-n", "--n-timesteps", type=int, default=None, help="override the config's n_timesteps")
    p.add_argument("-f", "--log-folder", default="logs", help="training runs (reused when finished; default logs)")
    p.add_argument("-conf", "--conf-file", default=None, help="hyperparameter YAML (default configs/<algo>.yml)")
    p.add_argument("--episodes", type=int, default=20, help="nominal evaluation episodes per model (default 20)")
    p.add_argument("--out", default="docs/reference", metavar="DIR", help="output folder (default docs/reference)")
    p.add_argument("-P", "--progress", action="store_true", help="show SB3's progress bar while training")
    p.add_argument("--eval-freq", type=int, default=10_000, help="learning-curve points every N steps (10 000)")
    p.add_argument("--grid", action="store_true", help="also fly each seed's model on the task's robustness grid cells")
    p.add_argument("--grid-config", default=None, help="robustness grid YAML (default configs/robustness.yaml)")
    p.add_argument("--grid-episodes", type=int, default=None, help="episodes per grid cell (default: the grid's)")
    p.add_argument("--jobs", type=int, default=1, help="grid cells (and checkpoint curves) in parallel (default 1)")
    p.add_argument(
        "--curves",
        default="evaluations",
        choices=["evaluations", "checkpoints"],
        help="learning curves from each run's evaluations.npz, or its checkpoints on the same nominal episodes",
    )
    p.add_argument("--curve-every", type=int, default=50_000, help="--curves checkpoints: every N steps (50 000)")
    p.add_argument("--curve-episodes", type=int, default=10, help="--curves checkpoints: episodes per point (10)")
    p.add_argument(
        "--curve-faults", action="store_true", help="--curves checkpoints: episodes of the runs' training faults"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["fit-gate"]
    p.add_argument("--env", required=True, help=f"environment ID {list(ENV_IDS)}")
    p.add_argument("--seed", type=int, default=0, help="episode and fit seed (default 0)")
    p.add_argument("-conf", "--conf-file", default=None, help="fault-gate YAML (default configs/gate.yml)")
    p.add_argument("--policy", default=None, help="a residual policy's .zip: the gate goes beside it")
    p.add_argument("--out", default=None, help="the gate's .npz (default with --policy: <policy>_gate.npz beside it)")
    p.add_argument("--episodes", type=_positive_int, default=None, help="episodes per fault kind (default: config's)")
    p.add_argument("--held-out", type=int, default=None, help="fresh episodes per kind for the report (config's)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["tune"]
    p.add_argument("--algo", default="ppo", choices=["ppo"], help="RL algorithm (the search space is PPO's)")
    p.add_argument("--env", required=True, help=f"environment ID {list(ENV_IDS)}")
    p.add_argument("--trials", type=int, default=20, help="trials (default 20)")
    p.add_argument("--backend", default="optuna", choices=["optuna", "ray"], help="Optuna locally, or Ray Tune")
    p.add_argument("--address", default=None, help="Ray cluster to join (--backend ray; default: a local instance)")
    p.add_argument("-n", "--n-timesteps", type=int, default=50_000, help="training steps per trial (default 50 000)")
    p.add_argument("--evaluations", type=int, default=5, help="evaluations per trial, the pruning points (default 5)")
    p.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    p.add_argument("--seed", type=int, default=0, help="training and sampler seed, in [0, 1 000 000) (default 0)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs a Ray trial reserves (default 1)")
    p.add_argument("-conf", "--conf-file", default=None, help="start from this file's entry (default configs/ppo.yml)")
    p.add_argument("--out", default="fin-env-tune", metavar="DIR", help="output folder (default fin-env-tune)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p = parsers["demo"]
    p.add_argument("--out", default="fin-env-report", metavar="DIR", help="report folder (default fin-env-report)")
    p.add_argument("--episodes", type=int, default=20, help="episodes per cell of the controller-vs-RL sweep (20)")
    p.add_argument("--jobs", type=int, default=2, help="processes for the sweep (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--no-video", action="store_true", help="skip the controller-vs-PPO video")
    p = parsers["ekf"]
    add_common(p)
    p.add_argument("--duration", type=_positive_float, default=30.0, help="simulated seconds (default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of every sensor and position-fix draw (default 0)")
    p.add_argument("--policy", choices=["paper", "honest"], default="paper", help="EKF Q/R policy (default paper)")
    p.add_argument(
        "--mode", choices=["cycle", "sensor_rate"], default="cycle", help="one EKF step per fin cycle or per sample"
    )
    return parser
