"""The reproduction, claim by claim: the paper's runs on a head, and one change at a time.

:func:`run_reproduction` runs, for each head (a preset's name), the baseline grid - every
scene with the paper's three policies and the two as its code ran them - and then each
:class:`Variant` of :data:`VARIANTS`: one thing changed (head speed or acceleration,
dwell, fovea, table distance or layout, the credit rule, the round robin's stored order,
what counts as an attend event, one of the published code's differences), rerunning only
the policies the change touches. Every variant's claims are computed
(:func:`attention.trials.claims.compute_claims`) from its runs, and :func:`fixes` says
which change makes a claim that fails on the baseline hold. The result is plain JSON
(``tools/bench_reproduction.py --json``; docs/reproduction.md is written from it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .claims import CODE_ROLES, TEXT_ROLES, compute_claims
from .experiments import SCENES, run_one, scene_phase_list
from .pool import run_tasks

__all__ = ["BASELINE_POLICIES", "VARIANTS", "Variant", "fixes", "run_reproduction",
           "variant_scenario", "variant_head"]

BASELINE_POLICIES = ("paper", "round-robin", "scan", "paper-code", "round-robin-code",
                     "scan-code")
TEXT = tuple(TEXT_ROLES.values())
CODE = tuple(CODE_ROLES.values())


@dataclass(frozen=True)
class Variant:
    """One change from the baseline. ``policies``: the runs it changes (empty: none, a
    change of counting only); ``roles``: ``"text"`` or ``"code"``, whose claims it is for."""

    key: str
    factor: str
    label: str
    policies: tuple[str, ...] = TEXT
    roles: str = "text"
    velocity: float | None = None          # rad/s, both joints
    acceleration: float | None = None      # rad/s^2, both joints
    fovea: float | None = None             # fraction of the image
    dwell: float = 1.0
    table_scale: float = 1.0               # table positions scaled away from the robot
    table_yaw_deg: float = 0.0             # every table turned about its vertical
    point_order: str = "stored"            # the table client's list: see ORDERS
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    counting: str = "credits"


ORDERS = ("stored", "reversed", "shuffled", "by-y")

VARIANTS: tuple[Variant, ...] = (
    Variant("velocity=1", "head speed", "1 rad/s", velocity=1.0),
    Variant("velocity=4.5", "head speed", "4.5 rad/s", velocity=4.5),
    Variant("acceleration=2", "head acceleration", "2 rad/s^2", acceleration=2.0),
    Variant("acceleration=40", "head acceleration", "40 rad/s^2", acceleration=40.0),
    Variant("dwell=0.5", "dwell", "0.5 s", dwell=0.5),
    Variant("dwell=1.5", "dwell", "1.5 s (the code's time_in_point)", dwell=1.5),
    Variant("fovea=1", "fovea", "the whole image (the code's FOVEA)", fovea=1.0),
    Variant("fovea=0.25", "fovea", "a quarter of the image", fovea=0.25),
    Variant("tables=x1.5", "table distance", "1.5 x farther", table_scale=1.5),
    Variant("tables=x2", "table distance", "2 x farther", table_scale=2.0),
    Variant("tables=turned", "table layout", "tables turned 90 deg", table_yaw_deg=90.0),
    Variant("rule3=off", "credit rule", "no rule 3 (only the commanded point)",
            policies=("paper", "round-robin"),
            options={"paper": {"fovea_rule": False}, "round-robin": {"fovea_rule": False}}),
    Variant("order=reversed", "round-robin order", "stored order reversed",
            policies=("round-robin",), point_order="reversed"),
    Variant("order=shuffled", "round-robin order", "stored order shuffled",
            policies=("round-robin",), point_order="shuffled"),
    Variant("order=by-y", "round-robin order", "stored left to right",
            policies=("round-robin",), point_order="by-y"),
    Variant("count=entries", "attend event", "a point entering the fovea", policies=(),
            counting="entries"),
    Variant("count=code-log", "attend event", "the code's log (image, > 1 s)",
            policies=(), counting="code-log"),
    Variant("count=credit-gaps", "attend event", "unattended = time between credits",
            policies=(), counting="credit-gaps"),
    Variant("code:aim=exact", "the code's policies", "exact aim", policies=CODE[:2],
            roles="code", options={p: {"aim": "exact"} for p in CODE[:2]}),
    Variant("code:move=profile", "the code's policies", "full-speed moves, not 1 s",
            policies=CODE[:2], roles="code", options={p: {"move_time": None} for p in CODE[:2]}),
    Variant("code:time_in_point=0", "the code's policies", "time_in_point 0 s",
            policies=CODE[:2], roles="code",
            options={p: {"time_in_point": 0.0} for p in CODE[:2]}),
)


def variant_head(config: Any, v: Variant) -> Any:
    """The head file with the variant's speed, acceleration and fovea (the others kept);
    a speed is capped at what the servo model allows (the file's own check)."""
    from neck_driver.control_table import MODEL_BY_NAME
    from neck_driver.units import RAD_S_PER_VELOCITY_UNIT

    joints = {}
    for name in ("pan", "tilt"):
        j = getattr(config, name)
        changes: dict[str, float] = {}
        if v.velocity is not None:
            cap = round(MODEL_BY_NAME[j.model].velocity_limit * RAD_S_PER_VELOCITY_UNIT, 3)
            changes["max_velocity"] = min(v.velocity, cap)
        if v.acceleration is not None:
            changes["max_acceleration"] = v.acceleration
        joints[name] = replace(j, **changes)
    camera = config.camera if v.fovea is None else replace(config.camera, fovea=v.fovea)
    return replace(config, camera=camera, **joints)


def _order(points: Sequence[Sequence[float]], how: str) -> list[tuple[float, ...]]:
    pts = [tuple(float(x) for x in p) for p in points]
    if how == "stored":
        return pts
    if how == "reversed":
        return pts[::-1]
    if how == "shuffled":
        return [pts[i] for i in np.random.default_rng(1).permutation(len(pts))]
    if how == "by-y":
        return sorted(pts, key=lambda p: (-p[1], -p[0]))
    raise ValueError(f"point_order must be one of {', '.join(ORDERS)}, got {how!r}")


def variant_scenario(scenario: Any, v: Variant) -> Any:
    """The scenario with the variant's table positions, turn and table point order."""
    from ..clients.table import TABLE_POINTS
    from .scenario import EdgeSpec

    def move(e: EdgeSpec) -> EdgeSpec:
        if not e.is_transform or e.source != scenario.robot or e.xyz is None:
            return e
        if e.rpy is None and v.table_yaw_deg:
            raise ValueError(f"a table turn needs rpy transforms; edge {e.source} -> "
                             f"{e.target} is given as a quaternion")
        x, y, z = e.xyz
        rpy = e.rpy if e.rpy is not None else (0.0, 0.0, 0.0)
        moved = replace(e, xyz=(x * v.table_scale, y * v.table_scale, z))
        if e.rpy is None:
            return moved
        return replace(moved, rpy=(rpy[0], rpy[1], rpy[2] + float(np.radians(v.table_yaw_deg))))

    points = dict(scenario.client_points)
    if v.point_order != "stored":
        points["table"] = _order(points.get("table", TABLE_POINTS), v.point_order)
    return replace(scenario, edges=[move(e) for e in scenario.edges],
                   events=[replace(ev, edge=move(ev.edge)) if ev.edge is not None else ev
                           for ev in scenario.events],
                   client_points=points)


def _trial(task: tuple) -> dict[str, Any]:
    head_name, v, scene, policy, duration, seed = task
    from neck_driver.presets import load_head

    from .scenario_file import bundled_scenarios, load_scenario

    head = variant_head(load_head(head_name), v)
    scenario = variant_scenario(load_scenario(bundled_scenarios()[scene]), v)
    run = run_one(scene, policy, duration, seed, v.dwell, head, scenario=scenario,
                  policy_options=v.options.get(policy), bound=False)
    for k in ("series", "plan"):
        run.pop(k, None)
    run["head"], run["variant"] = head_name, v.key
    return run


BASE = Variant("baseline", "baseline", "the paper's setup on this head", policies=BASELINE_POLICIES)

Progress = Callable[[int, int, dict[str, Any]], None]


def run_reproduction(heads: Sequence[str] = ("default", "tiago"),
                     variants: Sequence[Variant] = VARIANTS, *, scenes: Sequence[str] = SCENES,
                     policies: Sequence[str] = BASELINE_POLICIES,
                     duration: float | None = None, seed: int = 0, jobs: int = 1,
                     progress: Progress | None = None) -> dict[str, Any]:
    """Baseline and variants for each head (see the module docstring); ``policies`` are
    the baseline's (the claims of a role set whose runs are missing are left out)."""
    from neck_driver.presets import load_head

    wall0 = time.perf_counter()
    tasks = [(h, v, s, p, duration, seed) for h in heads for v in (BASE, *variants)
             for s in scenes for p in v.policies if p in policies]
    runs: dict[tuple[str, str, str, str], dict[str, Any]] = {}

    def done(run: dict[str, Any]) -> None:
        runs[(run["head"], run["variant"], run["scene"], run["policy"])] = run
        if progress is not None:
            progress(len(runs), len(tasks), run)

    run_tasks(_trial, tasks, jobs, done)
    out: dict[str, Any] = {"schema": 1, "duration_s": duration, "seed": seed, "heads": {}}
    for h in heads:
        phases = {s: scene_phase_list(s, load_head(h), duration) for s in scenes}

        def grid(v: Variant, h: str = h, phases: dict = phases) -> dict[str, Any]:
            return {"scenes": {s: {"phases": phases[s], "policies": {
                p: runs[(h, v.key if p in v.policies else "baseline", s, p)]
                for p in policies}} for s in scenes}}

        base = grid(BASE)
        entry: dict[str, Any] = {
            "baseline": {"claims": compute_claims(base) + compute_claims(base, CODE_ROLES),
                         "grid": base},
            "variants": {}}
        for v in variants:
            roles = CODE_ROLES if v.roles == "code" else TEXT_ROLES
            entry["variants"][v.key] = {
                "factor": v.factor, "label": v.label, "policies": list(v.policies),
                "claims": compute_claims(grid(v), roles, v.counting)}
        out["heads"][h] = entry
    out["variants"] = [{"key": v.key, "factor": v.factor, "label": v.label,
                        "roles": v.roles} for v in variants]
    out["wall_s"] = time.perf_counter() - wall0
    return out


def fixes(entry: dict[str, Any]) -> dict[str, dict[str, list[str]]]:
    """Per baseline claim: the variants under which it holds when it failed (``fixed_by``)
    or fails when it held (``broken_by``)."""
    base = {c["id"]: c["holds"] for c in entry["baseline"]["claims"]}
    out: dict[str, dict[str, list[str]]] = {cid: {"fixed_by": [], "broken_by": []}
                                            for cid in base}
    for key, var in entry["variants"].items():
        for c in var["claims"]:
            if c["id"] not in base or c["holds"] == base[c["id"]]:
                continue
            out[c["id"]]["fixed_by" if c["holds"] else "broken_by"].append(key)
    return out
