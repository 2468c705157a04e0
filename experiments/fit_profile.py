"""Fit the learner's policy mean to a CoM-velocity profile: what can a basis represent?

Usage: python experiments/fit_profile.py OUT_DIR SPEC [--fit box|trajectory] [--rounds N]
       [--ridge R] [--max-tilt DEG] [--template RUN] [--seeds 0-4] [--set learner.n_basis_t=20 ...]

SPEC is a ``hoapcom.sim.policies.parse_policy`` spec that depends on time only (``constant:V@T0-T1``
windows; 0 m/s outside them, as the learner has no "hold"). Two ways to fit theta by least
squares (``hoapcom.learn.fit_weights``) to the profile's velocity:

- ``--fit box`` (default): at every decision time (every ``sim.learning_dt``) on an even grid of
  CoM x over the whole state box. The fitted mean comes out independent of x (up to the ridge):
  this is the best the time axis of the basis can do with the profile, played open loop.
- ``--fit trajectory``: only at the states a closed loop visits (DAgger). Round 0 plays the
  profile and records its states; each round fits to all states recorded so far, plays the
  fitted deterministic policy and adds the states *it* visits. The fit may use the x axis, but
  the weights of the x cells no trajectory visited are left to the ridge: a closed loop that
  strays there meets arbitrary actions (``--ridge`` trades this off).

Each round plays the fitted policy once (``--rounds``; with ``--fit box`` every round refits
the same data, so 1 round is enough).

The best round's weights (highest momentum among the fitted policies that neither fall nor
jump nor tilt a foot more than ``--max-tilt`` degrees, default 2: the "feet flat" line of
docs/reproduction.md) are written as ``OUT_DIR/seed_N/checkpoint.npz`` for each seed: the
template run's checkpoint of that seed (default ``docs/results/paper``: same features, same
scaling, its critic weights) with theta replaced. ``--init-from OUT_DIR`` of ``hoapcom.train``
starts learning from it, and ``python -m hoapcom.evaluate --policy OUT_DIR/seed_0/checkpoint.npz``
plays it. One JSON line per round is appended to ``OUT_DIR/rounds.jsonl``.

``--set SECTION.FIELD=VALUE`` (and ``--config FILE``) change the template's configuration,
e.g. the basis (``learner.width_scale``, ``learner.n_basis_t``): the checkpoints then record
the changed configuration, with the critic weights set to 0 if the features changed (the
basis or ``run.state_x_range_m``: ``RunConfig.feature_differences``; train with the same
``--set`` values to start from them).
"""

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np
from hoapcom.learn import ActorCritic, CheckpointError, GaussianBasis, fit_weights, save_checkpoint
from hoapcom.sim.episode import run_episode
from hoapcom.sim.errors import PolicyError
from hoapcom.sim.policies import parse_policy

from hoapcom.app.adapters import LearnedPolicy, build_env, make_scaler
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import USER_ERRORS
from hoapcom.app.run_folder import checkpoint_path
from hoapcom.app.sources import add_config_arguments, load_run_config, parse_seeds

ap = argparse.ArgumentParser(prog="python experiments/fit_profile.py")
ap.add_argument("out", type=Path, help="folder for seed_N/checkpoint.npz and rounds.jsonl")
ap.add_argument("spec", help="a time-only hoapcom.sim.policies.parse_policy spec")
ap.add_argument("--template", type=Path, default=Path("docs/results/paper"), metavar="RUN")
ap.add_argument("--seeds", default="0", help="seeds to write checkpoints for (default 0)")
ap.add_argument("--fit", choices=("box", "trajectory"), default="box", help="see above")
ap.add_argument("--rounds", type=int, default=1, help="fit-and-play rounds (default 1)")
ap.add_argument("--ridge", type=float, default=1e-4, help="ridge of the fit (default 1e-4)")
ap.add_argument(
    "--max-tilt", type=float, default=2.0, metavar="DEG", help="foot-tilt limit of the best round"
)
add_config_arguments(
    ap, "TOML applied on top of the template's configuration", "learner.n_basis_t=20"
)
args = ap.parse_args()
if args.rounds < 1:
    ap.error(f"--rounds {args.rounds}: give at least 1")
BAD_INPUT: tuple[type[Exception], ...] = (*USER_ERRORS, CheckpointError, PolicyError)
try:
    seeds = parse_seeds(args.seeds)
    templates = {s: read_seed_checkpoint(checkpoint_path(args.template, s)) for s in seeds}
    cfg = load_run_config(args.config, args.overrides, base=templates[seeds[0]].config)
    profile = parse_policy(args.spec)
except BAD_INPUT as exc:  # bad input: say what, without a traceback
    ap.error(str(exc))
same_features = not cfg.feature_differences(templates[seeds[0]].config)
scaler = make_scaler(cfg)
basis = GaussianBasis.from_config(cfg.learner)


def label(t: float) -> float:
    v = profile(0.0, t)
    return 0.0 if v is None else float(v)


def box_states() -> tuple[np.ndarray, np.ndarray]:
    """The decision times x an even CoM-x grid (4 points per basis centre) over the box."""
    c = cfg.learner
    n_steps = round(cfg.task.episode_length / cfg.task.learning_dt)
    ts = np.arange(n_steps) * cfg.task.learning_dt
    xs = np.linspace(c.x_low, c.x_high, 4 * c.n_basis_x)
    grid = np.array([(x, t) for x in xs for t in ts])
    return grid, np.array([label(t) for _, t in grid])


def play(env, policy):  # type: ignore[no-untyped-def]
    transitions, outcome = run_episode(env, policy)
    states = [scaler.state(tr.com_x, tr.t) for tr in transitions]
    return np.array(states), np.array([label(tr.t) for tr in transitions]), outcome


def row_of(k: int, outcome, fit_rms: float | None, wall: float) -> dict:  # type: ignore[no-untyped-def]
    return {
        "round": k,
        "spec": args.spec,
        "momentum": outcome.momentum,
        "hit_time": outcome.hit_time if outcome.hit else None,
        "fell": outcome.fell,
        "jumped": outcome.jumped,
        "foot_tilt_max_deg": outcome.foot_tilt_max_deg,
        "zmp_margin_min": outcome.zmp_margin_min,
        "com_x_min": outcome.com_x_min,
        "com_x_max": outcome.com_x_max,
        "fit_rms": fit_rms,
        "fit": args.fit,
        "ridge": args.ridge,
        "overrides": args.overrides,
        "wall_seconds": wall,
    }


args.out.mkdir(parents=True, exist_ok=True)
env = build_env(cfg)
t0 = time.perf_counter()
X, y, o = play(env, profile)
if args.fit == "box":
    X, y = box_states()
rows = [row_of(0, o, None, time.perf_counter() - t0)]
print(f"round 0 (the profile itself): momentum {o.momentum:.4f} tilt {o.foot_tilt_max_deg:.1f}")
best: tuple[float, np.ndarray, int] | None = None
for k in range(1, args.rounds + 1):
    t0 = time.perf_counter()
    theta = fit_weights(basis, X, y, ridge=args.ridge)
    rms = float(np.sqrt(np.mean((basis.batch(X) @ theta - y) ** 2)))
    learner = ActorCritic(cfg.learner)
    learner.warm_start(theta, np.zeros(basis.n_features))
    Xk, yk, o = play(env, LearnedPolicy(learner, scaler))
    if args.fit == "trajectory":
        X, y = np.vstack([X, Xk]), np.concatenate([y, yk])
    rows.append(row_of(k, o, rms, time.perf_counter() - t0))
    print(
        f"round {k}: fit rms {rms:.4f} m/s on {len(y)} states; fitted policy momentum "
        f"{o.momentum:.4f} fell={o.fell} tilt {o.foot_tilt_max_deg:.1f} deg",
        flush=True,
    )
    ok = not (o.fell or o.jumped) and o.foot_tilt_max_deg <= args.max_tilt
    if ok and (best is None or o.momentum > best[0]):
        best = (o.momentum, theta, k)
env.close()
with open(args.out / "rounds.jsonl", "a") as f:
    for r in rows:
        f.write(json.dumps(r) + "\n")
if best is None:
    raise SystemExit(
        f"every fitted policy fell, jumped or tilted a foot more than {args.max_tilt} deg: no "
        "checkpoint written (try more --rounds, another --ridge or a finer basis)"
    )
for s, src in templates.items():
    payload = copy.deepcopy(src.payload)
    payload["run"] = cfg.to_dict()
    payload["learner"]["config"] = cfg.learner.to_dict()
    payload["learner"]["theta"] = best[1]
    # Not the template's training history: the fitted weights have none (0 episodes learnt).
    payload["metrics"]["rows"], payload["evals"]["rows"] = [], []
    payload["episode"] = payload["learner"]["episode"] = 0
    payload["train_wall_seconds"] = 0.0
    payload["fitted_profile"] = {
        "spec": args.spec,
        "fit": args.fit,
        "round": best[2],
        "momentum": best[0],
        "ridge": args.ridge,
        "overrides": args.overrides,
        "template": str(args.template),
    }
    if not same_features:
        payload["learner"]["w"] = np.zeros(basis.n_features)
    checkpoint_path(args.out, s).parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(checkpoint_path(args.out, s), payload)
print(f"best: round {best[2]}, {best[0]:.4f} kg m/s -> {args.out}/seed_N/checkpoint.npz")
