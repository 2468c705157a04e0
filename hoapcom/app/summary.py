"""``summary.json`` of a finished run: baseline vs. learned momentum, ratio, convergence, falls."""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hoapcom.app.analysis import CONVERGENCE_DEFINITION, convergence
from hoapcom.app.checkpoints import read_seed_checkpoint
from hoapcom.app.config import RunConfig
from hoapcom.app.run_folder import (
    EVAL_COLUMNS,
    METRICS_COLUMNS,
    OUTCOME_KEYS,
    RunFolder,
    checkpoint_path,
    finite_json,
    machine_info,
    read_sittings,
    table_rows,
)
from hoapcom.app.selections import selection_summaries
from hoapcom.app.task_reference import paper_numbers, score_label
from hoapcom.sim.config import TaskConfig


@dataclass(frozen=True)
class TrainedSeed:
    """What the summary reads of one trained seed."""

    rows: list[list[Any]]  # metrics.csv rows (the checkpoint's)
    evals: list[list[Any]]  # evals.csv rows, then the final evaluation as one more row
    wall: float  # training wall time [s]
    final: dict[str, Any]  # the final policy's outcome
    paper_rule: dict[str, Any] | None  # its outcome under the paper's rule, if played

    @property
    def curve(self) -> list[float]:
        """The training episodes' ball momentum (NaN where none)."""
        return [math.nan if r[3] is None else float(r[3]) for r in self.rows]


def read_trained_seed(out: Path, seed: int) -> TrainedSeed:
    """Seed ``seed``'s tables (from its checkpoint) and final evaluation."""
    ck = read_seed_checkpoint(checkpoint_path(out, seed))
    final = RunFolder(out).seed(seed).final_eval()
    evals = table_rows(ck.payload["evals"], EVAL_COLUMNS)
    evals.append(_outcome_as_eval_row(seed, ck.episode, final["outcome"]))
    return TrainedSeed(
        rows=ck.payload["metrics"]["rows"],
        evals=evals,
        wall=float(ck.payload["train_wall_seconds"]),
        final=final["outcome"],
        paper_rule=final["paper_rule"]["outcome"] if "paper_rule" in final else None,
    )


def build_summary(out: Path, config: RunConfig) -> dict[str, Any]:
    """summary.json of a finished run (every seed trained and evaluated)."""
    baseline = json.loads((out / "baseline.json").read_text())["outcome"]
    b = baseline["momentum"]
    seeds = {s: read_trained_seed(out, s) for s in config.seeds}
    learned = {s: t.final for s, t in seeds.items()}
    paper_rule = {s: t.paper_rule for s, t in seeds.items() if t.paper_rule is not None}
    all_rows = [r for t in seeds.values() for r in t.rows]
    train_wall = sum(t.wall for t in seeds.values())
    moms = [float(learned[s]["momentum"]) for s in config.seeds]
    mean = statistics.fmean(moms)
    std = statistics.pstdev(moms) if len(moms) > 1 else 0.0
    n_ep = len(all_rows)
    falls = sum(int(r[4]) for r in all_rows)
    jumps = sum(int(r[5]) for r in all_rows)
    both = sum(int(r[4] or r[5]) for r in all_rows)
    late = falls_after_last_step(all_rows, config)
    sittings = read_sittings(out)
    wall_total = sum(float(s.get("elapsed_seconds", 0.0)) for s in sittings)
    to_ratio = {
        f"{r:.1f}": {str(s): episodes_to_ratio(t.evals, b, r) for s, t in seeds.items()}
        for r in RATIO_MILESTONES
    }
    paper = paper_rule_summary(paper_rule, config.seeds, b) if paper_rule else None
    w, frac = config.moving_average_window, config.converge_fraction
    conv = convergence({str(s): t.curve for s, t in seeds.items()}, w, frac)
    selections = selection_summaries(out, config, b)
    summary = {
        "learner": config.learner.kind,
        "baseline_momentum": b,
        "learned_momentum_mean": mean,
        "learned_momentum_std": std,
        "learned_momentum_std_definition": "population std (ddof=0) over seeds",
        "learned_momentum_per_seed": {str(s): m for s, m in zip(config.seeds, moms, strict=True)},
        "ratio": mean / b if b else None,
        "episodes_to_converge": conv.episodes,
        "episodes_to_converge_per_seed": conv.per_seed,
        "episodes_to_converge_definition": CONVERGENCE_DEFINITION.format(
            window=w, fraction=frac, score=score_label(config.task.kind)
        ),
        "training_momentum_last_window_mean": conv.last_window_mean,
        "fall_share": falls / n_ep if n_ep else None,
        "jump_share": jumps / n_ep if n_ep else None,
        "fall_or_jump_share": both / n_ep if n_ep else None,
        "fall_or_jump_share_definition": "share of all training episodes (all seeds) ended "
        "by a fall or by both feet off the ground (reward -5)",
        "fall_or_jump_after_last_step_share": late / n_ep if n_ep else None,
        "fall_or_jump_after_last_step_share_definition": "share of all training episodes "
        "ended by a fall or a jump with every learning step played (n_steps = "
        "(task.episode_length - task.policy_start) / task.learning_dt): in the stand after the "
        "episode (task.recovery_time > 0) or within the last learning step",
        "final_policy_falls": sum(bool(o["fell"]) for o in learned.values()),
        "final_policy_jumps": sum(bool(o["jumped"]) for o in learned.values()),
        "final_policy_zmp_margin_min": min(
            (o["zmp_margin_min"] for o in learned.values() if o["zmp_margin_min"] is not None),
            default=None,
        ),
        "final_policy_foot_tilt_max_deg": max(
            (
                o["foot_tilt_max_deg"]
                for o in learned.values()
                if o["foot_tilt_max_deg"] is not None
            ),
            default=None,
        ),
        "final_policy_rule": {
            "recovery_time": config.task.recovery_time,
            "max_foot_tilt_deg": config.task.max_foot_tilt_deg,
            **{k: getattr(config.task, k) for k in TaskConfig.TRAINING_ONLY},
        },
        "final_policy_paper_rule": paper,
        "episodes_to_ratio": to_ratio,
        "episodes_to_ratio_definition": "per seed, the training episodes behind the first "
        "deterministic play (evals.csv: an episodic learner's mean every generation, the "
        "actor-critic's run.eval_every evaluations; then the final evaluation) whose "
        "momentum reached this multiple of the hold baseline's without a fall or jump; "
        "null if none did",
        "evaluation_episodes": sum(len(t.evals) for t in seeds.values()),
        **selections,
        "baseline": {k: baseline.get(k) for k in OUTCOME_KEYS},
        "episodes": config.episodes,
        "seeds": list(config.seeds),
        "training_episodes_total": n_ep,
        "train_wall_seconds": train_wall,
        # the actor-critic trains one seed per process; an episodic learner's train_wall
        # is the wall time of its generations on all workers together
        "episodes_per_minute_per_process": 60.0 * n_ep / train_wall
        if train_wall and not config.learner.episodic
        else None,
        "training_episodes_per_minute": 60.0 * n_ep / train_wall
        if train_wall and config.learner.episodic
        else None,
        "wall_seconds": wall_total,
        "sittings": len(sittings),
        "machine": machine_info(),
        "paper": paper_numbers(config.task.kind),
    }
    return finite_json(summary)


#: summary.json's episodes_to_ratio: these multiples of the hold baseline's momentum
RATIO_MILESTONES = (2.0, 2.3)


def episodes_to_ratio(evals: list[list[Any]], baseline: float, ratio: float) -> int | None:
    """The ``episode`` of the first eval row at >= ratio x baseline that neither fell nor
    jumped (None if none)."""
    i_ep, i_m, i_f, i_j = (EVAL_COLUMNS.index(c) for c in ("episode", "momentum", "fell", "jumped"))
    for r in evals:
        if r[i_m] is not None and r[i_m] >= ratio * baseline and not (r[i_f] or r[i_j]):
            return int(r[i_ep])
    return None


def _outcome_as_eval_row(seed: int, episode: int, outcome: dict[str, Any]) -> list[Any]:
    cells = {**outcome, "seed": seed, "episode": episode, "return": outcome.get("episode_return")}
    return [cells.get(c) for c in EVAL_COLUMNS]


def paper_rule_summary(
    outcomes: dict[int, dict[str, Any]], seeds: tuple[int, ...], baseline: float
) -> dict[str, Any]:
    """The final policies played under the paper's rule (no stand, no heel-lift fall)."""
    per = {str(s): outcomes[s]["momentum"] for s in seeds if s in outcomes}
    moms = [float(v) for v in per.values() if v is not None]
    mean = statistics.fmean(moms) if moms else None
    return {
        "momentum_per_seed": per,
        "momentum_mean": mean,
        "momentum_std": statistics.pstdev(moms) if len(moms) > 1 else 0.0 if moms else None,
        "ratio": mean / baseline if mean is not None and baseline else None,
        "falls": sum(bool(outcomes[s]["fell"]) for s in seeds if s in outcomes),
        "jumps": sum(bool(outcomes[s]["jumped"]) for s in seeds if s in outcomes),
        "foot_tilt_max_deg": max(
            (outcomes[s]["foot_tilt_max_deg"] for s in seeds if s in outcomes), default=None
        ),
    }


def falls_after_last_step(rows: list[list[Any]], config: RunConfig) -> int:
    """Training episodes (metrics rows) that fell or jumped with every learning step played."""
    task = config.task
    full = round((task.episode_length - task.policy_start) / task.learning_dt)
    i_fell, i_jumped, i_steps = (METRICS_COLUMNS.index(c) for c in ("fell", "jumped", "n_steps"))
    return sum(
        bool(r[i_fell] or r[i_jumped]) and r[i_steps] is not None and int(r[i_steps]) >= full
        for r in rows
    )


def print_summary(s: dict[str, Any], out: Path) -> None:
    """Print a run's summary, with the paper's numbers beside where it carries them (a
    punch's: :func:`hoapcom.app.task_reference.paper_numbers`)."""
    paper = s.get("paper")

    def f(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    def ref(*keys: str, pre: str = "") -> str:
        if not paper:
            return ""
        return f"   (paper {pre}{' +- '.join(format(paper[k], 'g') for k in keys)})"

    print(f"run folder: {out}")
    print(
        f"  hold baseline momentum   {f(s.get('baseline_momentum'), '.4f')} kg m/s"
        + ref("baseline_momentum")
    )
    print(
        f"  learned momentum         {f(s.get('learned_momentum_mean'), '.4f')} +- "
        f"{f(s.get('learned_momentum_std'), '.4f')} kg m/s over {len(s.get('seeds', []))} "
        f"seeds{ref('learned_momentum', 'learned_std')}"
    )
    print(f"  ratio                    {f(s.get('ratio'), '.2f')}{ref('ratio')}")
    rule = s.get("final_policy_rule") or {}
    if rule.get("recovery_time") or rule.get("max_foot_tilt_deg") or rule.get("min_zmp_margin"):
        paper_rule = s.get("final_policy_paper_rule") or {}
        zmp = rule.get("min_zmp_margin")
        print(
            f"  rule                     a fall in the {rule.get('recovery_time'):g} s stand after "
            f"the episode counts, heel lift > {rule.get('max_foot_tilt_deg'):g} deg is a fall"
            + (f", ZMP within {zmp * 1e3:g} mm of the edge is a fall" if zmp else "")
            + f"; under the paper's rule: ratio {f(paper_rule.get('ratio'), '.2f')}, "
            f"{paper_rule.get('falls')} falls"
        )
    to = s.get("episodes_to_ratio") or {}
    for r, per in to.items():
        if any(v is not None for v in per.values()):
            eps = ", ".join("-" if v is None else str(v) for v in per.values())
            print(f"  episodes to {r}x           {eps}   (per seed; -: not reached)")
    best = s.get("best_evaluated_policy")
    if best:
        missing = best.get("seeds_without_best_policy") or []
        best_eps = [v["episode"] for v in best["per_seed"].values() if v is not None]
        label = (
            "best standing play      "
            if s.get("learner", "actor_critic") != "actor_critic"
            else "best standing evaluation"
        )
        print(
            f"  {label} {f(best.get('momentum_mean'), '.4f')} +- "
            f"{f(best.get('momentum_std'), '.4f')} kg m/s, ratio {f(best.get('ratio'), '.2f')} "
            f"(seed_N/best.npz, episodes {best_eps}"
            f"{f'; none for seeds {missing}' if missing else ''})"
        )
    avg = s.get("tail_averaged_policy")
    if avg:
        missing = avg.get("seeds_without_averaged_policy") or []
        print(
            f"  tail-averaged policy     {f(avg.get('momentum_mean'), '.4f')} +- "
            f"{f(avg.get('momentum_std'), '.4f')} kg m/s, ratio {f(avg.get('ratio'), '.2f')}, "
            f"{avg.get('falls')} falls, {avg.get('jumps')} jumps (seed_N/averaged.npz"
            f"{f'; none for seeds {missing}' if missing else ''})"
        )
    if s.get("learner", "actor_critic") == "actor_critic":
        print(
            f"  episodes to converge     {f(s.get('episodes_to_converge'), 'd')}"
            + ref("episodes_to_converge", pre="~")
        )
    print(
        f"  falls / jumps (training) {f(s.get('fall_share'), '.1%')} / "
        f"{f(s.get('jump_share'), '.1%')} ({f(s.get('fall_or_jump_after_last_step_share'), '.1%')}"
        f" after the last learning step);  final policies: {s.get('final_policy_falls')} "
        f"falls, {s.get('final_policy_jumps')} jumps"
    )
    rate = (
        f"{f(s.get('training_episodes_per_minute'), '.1f')} training episodes/min"
        if s.get("training_episodes_per_minute")
        else f"{f(s.get('episodes_per_minute_per_process'), '.1f')} episodes/min per process"
    )
    print(f"  wall time                {f(s.get('wall_seconds'), '.0f')} s ({rate})")
