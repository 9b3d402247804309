"""A fault gate: a learned detector that switches a residual on once it recognises a fault the residual corrects.

On Hover a residual that corrects a weak, dead, stuck or mis-biased fin also acts where it has nothing reliable to
correct (actuator delays, buoyancy errors, currents, sensor noise), and there the robustness grid finds it worse than
the controller by hundredths of a degree, or, under a delay, on another swing of a chaotic heading. The gate leaves
those episodes to the controller, bit for bit: until it fires the policy flies the controller's commands; once it
fires (latched for the rest of the episode) the residual's.

The gate sees what the policy sees, so it needs no new sensor. Its features at step t of an episode are the
observation o_t, the mean and standard deviation of o_0 … o_t and t / ``horizon`` (``GateFeatures``); a small MLP
(one tanh layer) gives the probability that the episode carries one of the ``positives`` faults. Until it fires the
vehicle flies the controller, so the gate is fitted on controller-flown episodes (``fit_gate``): one batch per fault
kind, a cross-entropy that weighs the negatives' steps ``negative_weight`` times, and the firing threshold set to the
highest probability any negative training episode reached at any step, so the gate never fires on its own negative
episodes. The held-out report (fresh episodes of every kind) says how often and how early it fires on each.

The gate is a NumPy forward pass (no torch at run time), saved as a ``.npz`` of plain arrays beside the policy, and
named in the policy's ``residual.yml`` (``gate: <file>``), so a policy loaded by name or path carries it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fin_env.config import ConfigError

__all__ = [
    "FaultGate",
    "GateFeatures",
    "GateSwitch",
    "controller_episodes",
    "fit_gate",
    "gate_features",
    "held_out_report",
    "kind_seeds",
]

FORMAT = 1  # the .npz layout's version


def gate_features(obs: np.ndarray, mean: np.ndarray, std: np.ndarray, step: np.ndarray, horizon: int) -> np.ndarray:
    """The gate's input rows: the observation, the episode's running mean and standard deviation, step / horizon."""
    t = (np.asarray(step, dtype=np.float64) / float(horizon))[..., None]
    return np.concatenate([obs, mean, std, t], axis=-1)


def episode_features(obs: np.ndarray, valid: np.ndarray, horizon: int) -> np.ndarray:
    """``gate_features`` of every step of whole episodes: ``obs`` (episodes, steps, d), ``valid`` (episodes, steps).

    The running statistics of step t cover steps 0 … t (an episode's invalid steps, after its end, count nothing).
    """
    x = np.where(valid[..., None], obs, 0.0).astype(np.float64)
    n = np.maximum(np.cumsum(valid, axis=1), 1)[..., None]
    mean = np.cumsum(x, axis=1) / n
    std = np.sqrt(np.maximum(np.cumsum(x**2, axis=1) / n - mean**2, 0.0))
    step = np.broadcast_to(np.arange(obs.shape[1]), valid.shape)
    return gate_features(x, mean, std, step, horizon)


class GateFeatures:
    """Each row's running statistics of its episode's observations, step by step (``gate_features``' input).

    ``update`` takes the rows' current observations and which rows start an episode with them (None: every row
    goes on, after the first call, which starts every row), as ``ResidualPolicy`` hands them on.
    """

    def __init__(self, horizon: int) -> None:
        self.horizon = int(horizon)
        self._n: np.ndarray = np.zeros(0)
        self._sum: np.ndarray = np.zeros((0, 0))
        self._sq: np.ndarray = np.zeros((0, 0))

    def starting(self, obs: np.ndarray, episode_start: np.ndarray | None) -> np.ndarray:
        """The rows that start an episode (all of them when the batch's shape is new)."""
        if self._sum.shape != obs.shape:
            self._n, self._sum, self._sq = np.zeros(len(obs)), np.zeros(obs.shape), np.zeros(obs.shape)
            return np.ones(len(obs), dtype=bool)
        if episode_start is None:
            return np.zeros(len(obs), dtype=bool)
        return np.asarray(episode_start, dtype=bool)

    def update(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """The rows' features after adding ``obs`` (rows, d) to their episodes (``starts``: rows begun afresh)."""
        obs = np.asarray(obs, dtype=np.float64)
        self._n[starts], self._sum[starts], self._sq[starts] = 0.0, 0.0, 0.0
        self._n += 1.0
        self._sum += obs
        self._sq += obs**2
        mean = self._sum / self._n[:, None]
        std = np.sqrt(np.maximum(self._sq / self._n[:, None] - mean**2, 0.0))
        return gate_features(obs, mean, std, self._n - 1.0, self.horizon)


@dataclass(frozen=True)
class FaultGate:
    """The fitted detector: normalisation, one tanh layer, a logistic output and its firing threshold.

    Attributes:
        mean, std: the features' normalisation (from the training steps).
        w1, b1: the hidden layer (features → hidden); w2, b2: the output (hidden → 1 logit).
        threshold: the gate fires at a step whose probability exceeds it.
        horizon: the task's episode length in steps (scales the step feature).
        env: the environment ID it was fitted on.
        info: what the fit recorded (kinds, episodes, seed, held-out firing rates), kept in the file.
    """

    mean: np.ndarray
    std: np.ndarray
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: float
    threshold: float
    horizon: int
    env: str
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_features(self) -> int:
        """The width of the gate's input (3·observation + 1)."""
        return int(self.mean.shape[0])

    def probability(self, features: np.ndarray) -> np.ndarray:
        """P(a positive fault) of each feature row (any leading shape)."""
        z = np.tanh(((features - self.mean) / self.std) @ self.w1 + self.b1) @ self.w2 + self.b2
        return np.asarray(1.0 / (1.0 + np.exp(-z)))

    def save(self, path: Path) -> Path:
        """Write the gate as a ``.npz`` of plain arrays (no pickled objects); returns the path."""
        import json

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            np.savez(
                fh,
                format=np.array(FORMAT),
                mean=self.mean,
                std=self.std,
                w1=self.w1,
                b1=self.b1,
                w2=self.w2,
                b2=np.array(self.b2),
                threshold=np.array(self.threshold),
                horizon=np.array(self.horizon),
                env=np.array(self.env),
                info=np.array(json.dumps(self.info, sort_keys=True)),
            )
        return path

    @classmethod
    def load(cls, path: Path) -> FaultGate:
        """Read a gate written by ``save``.

        Raises:
            ConfigError: the file is missing, not a gate, or of another format version.
        """
        import json

        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"fault gate {str(path)!r}: no such file (write one with `fin-env fit-gate`)")
        try:
            with np.load(path, allow_pickle=False) as data:
                version = int(data["format"])
                if version != FORMAT:
                    raise ConfigError(f"fault gate {str(path)!r}: format {version}, this fin-env reads {FORMAT}")
                return cls(
                    mean=data["mean"],
                    std=data["std"],
                    w1=data["w1"],
                    b1=data["b1"],
                    w2=data["w2"],
                    b2=float(data["b2"]),
                    threshold=float(data["threshold"]),
                    horizon=int(data["horizon"]),
                    env=str(data["env"]),
                    info=json.loads(str(data["info"])),
                )
        except (KeyError, ValueError, OSError) as exc:
            raise ConfigError(f"fault gate {str(path)!r}: not a fin-env gate file ({exc})") from None


class GateSwitch:
    """A gate at work over a batch of episodes.

    Each row fires once its probability exceeds the threshold, and stays fired until its episode ends.
    """

    def __init__(self, gate: FaultGate) -> None:
        self.gate = gate
        self.features = GateFeatures(gate.horizon)
        self.fired = np.zeros(0, dtype=bool)

    def update(self, obs: np.ndarray, episode_start: np.ndarray | None) -> np.ndarray:
        """Which rows fly the residual at these observations (``episode_start`` as in ``GateFeatures``)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] * 3 + 1 != self.gate.n_features:
            raise ValueError(
                f"the fault gate reads {self.gate.n_features} features (3 × observation + 1), "
                f"this observation has {obs.shape[-1]} values"
            )
        starts = self.features.starting(obs, episode_start)
        if self.fired.shape != starts.shape:
            self.fired = np.zeros(len(obs), dtype=bool)
        self.fired[starts] = False
        self.fired |= self.gate.probability(self.features.update(obs, starts)) > self.gate.threshold
        return self.fired.copy()


def controller_episodes(env_id: str, degradation: Any, episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``episodes`` episodes of ``env_id`` under ``degradation`` flown by the membership controller alone.

    Returns:
        the observations (episodes, max_steps + 1, d: the reset's, then each step's) and which are valid (an episode
        that ends early leaves the rest invalid). Episode i is reset with seed ``seed + i``.
    """
    import gymnasium as gym

    from baselines.membership import MembershipController

    env = gym.make(env_id, degradation=degradation)
    horizon = int(env.spec.max_episode_steps) if env.spec and env.spec.max_episode_steps else 0
    if horizon <= 0:
        raise ConfigError(f"{env_id}: the fault gate needs an episode length (max_episode_steps)")
    controller = MembershipController(env.unwrapped.vehicle)  # type: ignore[attr-defined]
    size = int(np.prod(env.observation_space.shape or (0,)))
    obs_out = np.zeros((episodes, horizon + 1, size), dtype=np.float32)
    valid = np.zeros((episodes, horizon + 1), dtype=bool)
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        obs_out[i, 0], valid[i, 0] = obs, True
        for t in range(horizon):
            base, _ = controller.predict(obs[None], episode_start=np.array([t == 0]))
            obs, _, terminated, truncated, _ = env.step(base[0])
            if terminated or truncated:  # the last observation is the episode's end: no step reads it
                break
            obs_out[i, t + 1], valid[i, t + 1] = obs, True
    env.close()
    return obs_out, valid


@dataclass
class _Batch:
    features: np.ndarray  # (episodes, steps, F)
    valid: np.ndarray  # (episodes, steps)
    positive: bool
    name: str


KIND_SEEDS = 10_000  # seeds per fault kind and purpose (training or held out)


def kind_seeds(
    seed: int, n_positive: int, n_negative: int, episodes: int, held_out: int
) -> tuple[list[int], list[int]]:
    """The first seed of each kind's training episodes and of its held-out ones, positives first.

    Within ``seed``·10⁶ … ``seed``·10⁶ + 999 999: training positive j from + 10 000·j, negative j from
    + 100 000·(positives + 1) + 10 000·j, the held-out kinds in the free blocks of 10 000 from + 500 000 on, in
    order (with six positives or more, kind k from + 500 000 + 10 000·k); checked that no two blocks share a seed.

    Raises:
        ConfigError: more episodes per kind than a block holds, or more kinds than fit the million.
    """
    for name, value in (("episodes", episodes), ("held_out", held_out)):
        if value > KIND_SEEDS:
            raise ConfigError(f"fit_gate {name} = {value}: at most {KIND_SEEDS} per fault kind")
    base = int(seed) * 1_000_000
    negatives = base + 100_000 * (n_positive + 1)
    train = [base + KIND_SEEDS * j for j in range(n_positive)]
    train += [negatives + KIND_SEEDS * j for j in range(n_negative)]
    taken = set(train)
    free = (start for start in range(base + 500_000, base + 1_000_000, KIND_SEEDS) if start not in taken)
    held = list(itertools.islice(free, n_positive + n_negative))
    ends = sorted((start, start + KIND_SEEDS) for start in (*train, *held))
    overlap = any(end > nxt for (_, end), (nxt, _) in zip(ends, ends[1:], strict=False))
    if overlap or ends[-1][1] > base + 1_000_000 or len(held) < n_positive + n_negative:
        raise ConfigError(
            f"fit_gate: {n_positive} positive and {n_negative} negative fault kinds do not fit one seed's "
            "1 000 000 seeds without sharing some"
        )
    return train, held


def _collect(
    env_id: str, kinds: Mapping[str, Any], positive: bool, episodes: int, starts: Sequence[int], horizon: int
) -> list[_Batch]:
    """Each kind's controller-flown episodes (kind j from seed ``starts[j]``) with their features."""
    out = []
    for start, (name, degradation) in zip(starts, kinds.items(), strict=True):
        obs, valid = controller_episodes(env_id, degradation, episodes, start)
        out.append(_Batch(episode_features(obs, valid, horizon), valid, positive, name))
    return out


def fit_gate(
    env_id: str,
    positives: Mapping[str, Any],
    negatives: Mapping[str, Any],
    episodes: int = 200,
    seed: int = 0,
    hidden: int = 32,
    iterations: int = 1500,
    negative_weight: float = 3.0,
    held_out: int = 60,
    progress: Any = None,
) -> FaultGate:
    """Fit a gate on controller-flown episodes of each named fault kind (module docstring).

    Args:
        env_id: the task.
        positives: name → degradation spec (a list of items, ``[]`` for nominal) of the kinds to fire on.
        negatives: the same, of the kinds to leave to the controller.
        episodes: controller-flown episodes per kind.
        seed: the episodes' seeds lie in ``seed``·10⁶ … ``seed``·10⁶ + 999 999 (``kind_seeds``); the fit's torch
            seed.
        hidden: the tanh layer's width.
        iterations: Adam steps of 4096 training steps each.
        negative_weight: how much more a negative step's error costs than a positive one's.
        held_out: fresh episodes per kind for the report in ``info["held_out"]`` (0: none).
        progress: called with a line of text after each stage (None: quiet).
    """
    import gymnasium as gym
    import torch

    if not positives or not negatives:
        raise ConfigError("fit_gate needs at least one positive and one negative fault kind")
    for name, value in (("episodes", episodes), ("hidden", hidden), ("iterations", iterations)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"fit_gate {name} = {value!r}: must be an integer ≥ 1")
    if not (math.isfinite(negative_weight) and negative_weight > 0):
        raise ConfigError(f"fit_gate negative_weight = {negative_weight!r}: must be a finite number > 0")
    spec = gym.spec(env_id)
    horizon = int(spec.max_episode_steps or 0)
    say = progress or (lambda _line: None)
    train, held = kind_seeds(seed, len(positives), len(negatives), episodes, held_out)
    batches = _collect(env_id, positives, True, episodes, train[: len(positives)], horizon)
    batches += _collect(env_id, negatives, False, episodes, train[len(positives) :], horizon)
    say(f"flew {episodes} controller episodes of each of {len(batches)} fault kinds")
    x = np.concatenate([b.features[b.valid] for b in batches])
    y = np.concatenate([np.full(int(b.valid.sum()), float(b.positive)) for b in batches])
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-6
    torch.manual_seed(int(seed))
    generator = torch.Generator().manual_seed(int(seed))
    first, last = torch.nn.Linear(x.shape[1], hidden), torch.nn.Linear(hidden, 1)
    net = torch.nn.Sequential(first, torch.nn.Tanh(), last)
    inputs = torch.tensor((x - mean) / std, dtype=torch.float32)
    targets = torch.tensor(y, dtype=torch.float32)
    weights = torch.where(targets > 0, 1.0, float(negative_weight))
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3, weight_decay=1e-4)
    for _ in range(iterations):
        idx = torch.randint(0, len(inputs), (4096,), generator=generator)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(net(inputs[idx])[:, 0], targets[idx], weights[idx])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    gate = FaultGate(
        mean=mean,
        std=std,
        w1=first.weight.detach().numpy().T.astype(np.float64),
        b1=first.bias.detach().numpy().astype(np.float64),
        w2=last.weight.detach().numpy()[0].astype(np.float64),
        b2=float(last.bias.detach().numpy()[0]),
        threshold=1.0,
        horizon=horizon,
        env=env_id,
    )
    negative_peak = max(float(gate.probability(b.features[b.valid]).max()) for b in batches if not b.positive)
    info: dict[str, Any] = {
        "positives": sorted(positives),
        "negatives": sorted(negatives),
        "episodes": episodes,
        "seed": int(seed),
        "hidden": hidden,
        "iterations": iterations,
        "negative_weight": float(negative_weight),
        "final_loss": float(loss.item()),
    }
    gate = dataclasses.replace(gate, threshold=negative_peak)
    say(f"threshold {negative_peak:.6f}: the highest probability of any negative training step")
    if held_out:
        info["held_out"] = held_out_report(gate, positives, negatives, held_out, held)
    return dataclasses.replace(gate, info=info)


def held_out_report(
    gate: FaultGate, positives: Mapping[str, Any], negatives: Mapping[str, Any], episodes: int, starts: Sequence[int]
) -> dict[str, dict[str, float | None]]:
    """Per fault kind on fresh controller-flown episodes: how often the gate fires, and its median first step.

    Kind k (positives, then negatives) flies from seed ``starts[k]``; the step is None for a kind on which it never
    fired.
    """
    report: dict[str, dict[str, float | None]] = {}
    split = len(positives)
    for positive, kinds, seeds in ((True, positives, starts[:split]), (False, negatives, starts[split:])):
        for batch in _collect(gate.env, kinds, positive, episodes, seeds, gate.horizon):
            fires = (gate.probability(batch.features) > gate.threshold) & batch.valid
            fired = fires.any(axis=1)
            first = fires.argmax(axis=1)[fired]
            report[batch.name] = {
                "positive": float(positive),
                "fired": float(fired.mean()),
                "median_first_step": float(np.median(first)) if fired.any() else None,
            }
    return report


def kinds_of(entry: Mapping[str, Any], key: str, where: str) -> dict[str, Any]:
    """The ``key`` (positives or negatives) mapping of a gate config entry: name → degradation (``[]``: nominal)."""
    kinds = entry.get(key)
    if not isinstance(kinds, Mapping) or not kinds:
        raise ConfigError(f"{where}: {key!r} must map fault-kind names to degradation specs (got {kinds!r})")
    out: dict[str, Any] = {}
    for name, spec in kinds.items():
        if spec is not None and not isinstance(spec, Sequence | Mapping):
            raise ConfigError(f"{where}: {key}.{name} must be a degradation item, a list of them or [] (got {spec!r})")
        out[str(name)] = spec
    return out


GATE_KEYS = {"episodes", "hidden", "iterations", "negative_weight", "held_out", "positives", "negatives"}


def gate_entry(env_id: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The gate config entry of ``env_id`` (default ``configs/gate.yml``), its keys checked.

    Raises:
        ConfigError: no entry for the task, or a key the fit does not know.
    """
    from agents.shipped import CONFIG_DIR
    from fin_env.config import read_yaml, require_mapping

    path = Path(conf_file) if conf_file else CONFIG_DIR / "gate.yml"
    conf = require_mapping(read_yaml(path), path, "a fault-gate config")
    if env_id not in conf:
        raise ConfigError(f"{path}: no fault gate for {env_id!r} (entries: {sorted(conf)})")
    entry = require_mapping(conf[env_id], path, f"the fault gate of {env_id}")
    unknown = sorted(set(entry) - GATE_KEYS)
    if unknown:
        raise ConfigError(f"{path}: {env_id}: unknown key(s) {unknown}; allowed: {sorted(GATE_KEYS)}")
    return entry


def run_fit_gate(
    env_id: str,
    seed: int = 0,
    conf_file: str | Path | None = None,
    out: str | Path | None = None,
    policy: str | Path | None = None,
    episodes: int | None = None,
    held_out: int | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """``fin-env fit-gate``: fit the task's gate (``configs/gate.yml``) and save it.

    With ``policy`` (a residual policy's ``.zip``) the gate goes beside it and is named in the policy's residual file,
    so the policy loads with it.

    Returns:
        ``gate`` (the file), ``threshold``, ``held_out`` (per fault kind: ``fired``, ``median_first_step``),
        ``residual_file`` (the file that now names the gate, or None) and ``wall_time_s``.
    """
    import time

    import yaml

    from agents.policy_files import residual_file
    from fin_env.config import read_yaml, require_mapping

    entry = gate_entry(env_id, conf_file)
    target = None
    if policy is not None:
        policy = Path(policy)
        target = residual_file(policy)
        if policy.suffix != ".zip" or target is None:
            raise ConfigError(f"--policy {str(policy)!r}: not a residual policy's .zip (no residual file beside it)")
        meta = require_mapping(read_yaml(target), target, "a residual-policy file")
        if meta.get("env") != env_id:
            raise ConfigError(f"--policy {str(policy)!r} was trained on {meta.get('env')!r}, not {env_id!r}")
    if out is None:
        if policy is None:
            raise ConfigError("fit-gate needs --out (the gate's .npz) or --policy (the gate goes beside it)")
        out = policy.with_name(f"{policy.stem}_gate.npz")
    start = time.perf_counter()
    gate = fit_gate(
        env_id,
        kinds_of(entry, "positives", env_id),
        kinds_of(entry, "negatives", env_id),
        episodes=int(episodes if episodes is not None else entry.get("episodes", 200)),
        seed=seed,
        hidden=int(entry.get("hidden", 32)),
        iterations=int(entry.get("iterations", 1500)),
        negative_weight=float(entry.get("negative_weight", 3.0)),
        held_out=int(held_out if held_out is not None else entry.get("held_out", 60)),
        progress=progress,
    )
    path = gate.save(Path(out))
    if progress is not None:
        for kind, row in gate.info.get("held_out", {}).items():
            role = "fire on" if row["positive"] else "leave"
            when = "" if row["median_first_step"] is None else f", median first step {row['median_first_step']:g}"
            progress(f"  {kind} ({role}): fired in {row['fired']:.0%} of fresh episodes{when}")
    if target is not None:
        meta["gate"] = path.name if path.parent.resolve() == target.parent.resolve() else str(path.resolve())
        target.write_text(yaml.safe_dump(meta))
    return {
        "env": env_id,
        "gate": str(path),
        "threshold": gate.threshold,
        "held_out": gate.info.get("held_out", {}),
        "residual_file": None if target is None else str(target),
        "wall_time_s": time.perf_counter() - start,
    }
