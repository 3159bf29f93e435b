#!/usr/bin/env python3
"""Independent checker for gsg episode traces (JSON Lines from `gsg simulate --trace`).

Written from the contract (docs/contract.md §1) ("The game") and the trace schema alone, without
looking at the Rust implementation, so that it is a second, independent reading of the contract.
Standard library only (Python 3.11).

Usage:
    python3 tests/trace_check.py TRACE.jsonl [more files] [--quiet] [--limit N]
            [--no-attacker-policy]

Exit status 0 and a one-line summary when every file is clean; exit status 1 and one line per
violation (``FILE:LINE: message``) otherwise.

What is checked, per step (contract "One patrolling step" and "Fine points"):
  1. schema: exact key sets, types, agent ids matching the scenario counts, N x N density in
     [0, 1] with max exactly 1.0, episode -> steps t = 0, 1, ... -> summary, episode numbers.
  2. allocation: in the grid, defender cells distinct, attacker cells distinct.
  3. moves: defenders move by their action (off-grid = stay); an active attacker moves to an
     in-grid neighbour (never stays); a fleeing attacker takes the first of up, down, left, right
     that lies on a shortest path to the nearest edge; captured / fled attackers stay (action 4).
  4. statuses: the status after the step is exactly what steps 4, 5 and 7 imply from the status
     before the step, `signal_seen` and the positions after the move (capture beats fleeing; a
     fleeing attacker on an edge has fled; captured / fled are final); `signal_seen` only for an
     attacker active at the start of the step sharing a cell with a signalling drone; kappa == 0
     forces it, kappa == 1 forbids it.
  5. detection: only where a present attacker (active or fleeing before this step) shares the
     drone's cell after the move; beta == 0 forces it, beta == 1 forbids it.
  6. rewards: team = r_capture * captures - r_attack * sum(density of attackers still active
     after steps 4 and 5); drone reward = team + comm term; ranger reward = team; team bounds.
  7. termination: done exactly when t == T - 1 or every attacker is captured or fled.
  8. summary: steps, captures, fled and defender_utility (sum of team + all comm terms).
Extra check (contract "Attacker behaviour", on by default, --no-attacker-policy turns it off):
  an active attacker moves to a neighbour it has not visited this episode while one exists
  (its allocation cell counts as visited), and -- when the trace holds the run from episode 0,
  so that the persistent score map can be rebuilt from the episode lines -- to a neighbour of
  the highest score among its candidates (ties within 1e-9 are accepted).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

TOL = 1e-9

# move index -> (d_row, d_col); row 0 is the top, so "up" is row - 1.
MOVES = {0: (-1, 0), 1: (1, 0), 2: (0, -1), 3: (0, 1), 4: (0, 0)}
MOVE_NAMES = {0: "up", 1: "down", 2: "left", 3: "right", 4: "stay"}
COMM_SIGNAL, COMM_NOTIFY, COMM_NOOP = 0, 1, 2
COMM_NAMES = {0: "signal", 1: "notify", 2: "no-op"}
STATUSES = ("active", "fleeing", "captured", "fled")
PRESENT = ("active", "fleeing")
FINAL = ("captured", "fled")
LEGAL_NEXT = {
    "active": {"active", "fleeing", "captured", "fled"},
    "fleeing": {"fleeing", "captured", "fled"},
    "captured": {"captured"},
    "fled": {"fled"},
}

EPISODE_KEYS = {"type", "episode", "scenario", "density", "allocation"}
SCENARIO_INT_KEYS = ("grid", "n_drones", "n_rangers", "n_attackers", "T")
SCENARIO_NUM_KEYS = ("beta", "kappa", "r_capture", "r_attack", "r_comm_hit", "r_comm_miss")
SCENARIO_KEYS = set(SCENARIO_INT_KEYS) | set(SCENARIO_NUM_KEYS)
STEP_KEYS = {"type", "episode", "t", "actions", "positions", "detected", "signal_seen",
             "status", "rewards", "done"}
SUMMARY_KEYS = {"type", "episode", "steps", "defender_utility", "captures", "fled"}


# ----------------------------------------------------------------------------- small helpers

def is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def is_num(x) -> bool:
    return (is_int(x) or isinstance(x, float)) and math.isfinite(x)


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=TOL)


def fmt_cell(c) -> str:
    return f"[{c[0]},{c[1]}]"


class _DupKey(ValueError):
    pass


def _pairs_no_dup(pairs):
    d = {}
    for k, v in pairs:
        if k in d:
            raise _DupKey(f"duplicate key {k!r}")
        d[k] = v
    return d


def _no_constant(name):
    raise ValueError(f"non-finite number {name} is not JSON")


def parse_json(text: str):
    return json.loads(text, object_pairs_hook=_pairs_no_dup, parse_constant=_no_constant)


def key_diff(obj: dict, want: set) -> str | None:
    have = set(obj)
    missing = sorted(want - have)
    extra = sorted(have - want)
    if not missing and not extra:
        return None
    parts = []
    if missing:
        parts.append("missing " + ", ".join(missing))
    if extra:
        parts.append("extra " + ", ".join(extra))
    return "; ".join(parts)


def in_grid(cell, n: int) -> bool:
    return 0 <= cell[0] < n and 0 <= cell[1] < n


def on_edge(cell, n: int) -> bool:
    r, c = cell
    return r == 0 or c == 0 or r == n - 1 or c == n - 1


def apply_move(cell, move: int, n: int):
    """The cell after `move`; a move off the grid is a stay."""
    dr, dc = MOVES[move]
    nxt = (cell[0] + dr, cell[1] + dc)
    return nxt if in_grid(nxt, n) else tuple(cell)


def flee_move(cell, n: int) -> int:
    """First of up, down, left, right on a shortest path to the nearest edge (4 if on an edge)."""
    r, c = cell
    dist = [r, n - 1 - r, c, n - 1 - c]  # up, down, left, right
    m = min(dist)
    if m == 0:
        return 4
    return dist.index(m)


def neighbours(cell, n: int):
    """In-grid 4-neighbours (no stay), in move order up, down, left, right."""
    out = []
    for mv in (0, 1, 2, 3):
        dr, dc = MOVES[mv]
        nxt = (cell[0] + dr, cell[1] + dc)
        if in_grid(nxt, n):
            out.append(nxt)
    return out


def distance_rank(n: int, sources) -> list[list[float]]:
    """dr(cell): rank of min Manhattan distance to `sources`, ascending, 1-based, ties averaged,
    scaled (rank - 1) / (n_cells - 1); farther = higher."""
    cells = [(r, c) for r in range(n) for c in range(n)]
    dist = {}
    for cell in cells:
        dist[cell] = min(abs(cell[0] - s[0]) + abs(cell[1] - s[1]) for s in sources)
    total = len(cells)
    ordered = sorted(dist.values())
    avg_rank = {}
    i = 0
    while i < total:
        j = i
        while j < total and ordered[j] == ordered[i]:
            j += 1
        # positions i..j-1 (0-based) share 1-based ranks i+1..j
        avg_rank[ordered[i]] = (i + 1 + j) / 2.0
        i = j
    denom = total - 1
    out = [[0.0] * n for _ in range(n)]
    for (r, c) in cells:
        out[r][c] = (avg_rank[dist[(r, c)]] - 1.0) / denom if denom > 0 else 0.0
    return out


def s_av_map(density, defender_cells) -> list[list[float]]:
    n = len(density)
    dr = distance_rank(n, defender_cells)
    return [[0.5 * density[r][c] + 0.5 * dr[r][c] for c in range(n)] for r in range(n)]


# ----------------------------------------------------------------------------- the checker

class _Episode:
    def __init__(self, number, scen, density, alloc, line):
        self.number = number
        self.line = line
        self.scen = scen
        self.n = scen["grid"]
        self.T = scen["T"]
        self.drones = [f"drone_{i}" for i in range(scen["n_drones"])]
        self.rangers = [f"ranger_{i}" for i in range(scen["n_rangers"])]
        self.attackers = [f"attacker_{i}" for i in range(scen["n_attackers"])]
        self.defenders = self.drones + self.rangers
        self.agents = self.defenders + self.attackers
        self.density = density
        self.pos = {a: tuple(alloc[a]) for a in self.agents} if alloc is not None else None
        self.status = {a: "active" for a in self.attackers}
        self.visited = {a: {self.pos[a]} for a in self.attackers} if self.pos else None
        self.semantic = alloc is not None and density is not None
        self.lost = False
        self.next_t = 0
        self.steps = 0
        self.done_seen = False
        self.utility = 0.0
        self.captures = 0
        self.fled = 0


class Checker:
    def __init__(self, attacker_policy: bool = True):
        self.violations: list[str] = []
        self.attacker_policy = attacker_policy
        self.ep: _Episode | None = None
        self.last_episode_number = None
        self.episodes = 0
        self.steps = 0
        # persistent attacker score map (rebuilt from the episode lines when the trace starts
        # at episode 0 and no episode line is broken); None = unavailable
        self.score = None
        self.score_ok = True
        self.lineno = 0

    # -- reporting
    def bad(self, msg: str, line: int | None = None):
        self.violations.append(f"line {self.lineno if line is None else line}: {msg}")

    # -- driver
    def feed(self, lineno: int, text: str):
        self.lineno = lineno
        if text.strip() == "":
            self.bad("empty line")
            return
        try:
            obj = parse_json(text)
        except (ValueError, _DupKey) as e:
            self.bad(f"not valid JSON: {e}")
            self._lose_line()
            return
        if not isinstance(obj, dict):
            self.bad("line is not a JSON object")
            self._lose_line()
            return
        kind = obj.get("type")
        if kind == "episode":
            self.on_episode(obj)
        elif kind == "step":
            self.on_step(obj)
        elif kind == "summary":
            self.on_summary(obj)
        else:
            self.bad(f"unknown or missing \"type\": {kind!r}")
            self._lose_line()

    def _lose_line(self):
        """An unreadable line inside an episode: later rule and count checks of that episode
        would only repeat the damage, so they are skipped."""
        ep = self.ep
        if ep is not None and not ep.lost:
            ep.lost = True
            ep.semantic = False
            self.bad(f"further checks of episode {ep.number} skipped after this unreadable line")

    def finish(self):
        if self.episodes == 0 and not self.violations:
            self.bad("trace holds no episode", line=max(self.lineno, 1))
        if self.ep is not None:
            self.bad(f"trace ends inside episode {self.ep.number} (no summary line)")
            self.ep = None

    # -- episode header
    def on_episode(self, obj):
        if self.ep is not None:
            self.bad(f"episode line while episode {self.ep.number} (line {self.ep.line}) "
                     "has no summary yet")
            self.ep = None
        self.episodes += 1
        ok = True
        kd = key_diff(obj, EPISODE_KEYS)
        if kd:
            self.bad(f"episode line keys: {kd}")
            ok = False
        number = obj.get("episode")
        if not is_int(number) or number < 0:
            self.bad(f"episode number must be a non-negative integer, got {number!r}")
            number = None
            ok = False
        elif self.last_episode_number is None:
            if number != 0 and self.attacker_policy:
                self.score_ok = False  # cannot rebuild the persistent score map
        elif number != self.last_episode_number + 1:
            self.bad(f"episode number {number} does not follow {self.last_episode_number}")
            self.score_ok = False
        if number is not None:
            self.last_episode_number = number

        scen = self._check_scenario(obj.get("scenario"))
        if scen is None:
            self.score_ok = False
            self.score = None
            # Without a scenario nothing below can be checked; swallow lines till the summary.
            self.ep = _Episode(number, {"grid": 0, "T": 0, "n_drones": 0, "n_rangers": 0,
                                        "n_attackers": 0}, None, None, self.lineno)
            self.ep.schema_only = True
            return
        n = scen["grid"]
        density = self._check_density(obj.get("density"), n)
        alloc = self._check_allocation(obj.get("allocation"), scen)
        ep = _Episode(number, scen, density, alloc, self.lineno)
        ep.schema_only = False
        self.ep = ep
        if density is None or alloc is None or number is None:
            ep.semantic = density is not None and alloc is not None
            self.score_ok = False
            self.score = None
            return
        if self.attacker_policy and self.score_ok:
            s_av = s_av_map(density, [alloc[d] for d in ep.defenders]) if ep.defenders else None
            if s_av is None:
                self.score_ok = False
                self.score = None
            elif self.score is None:
                if number == 0:
                    self.score = s_av
                else:
                    self.score_ok = False
            else:
                self.score = [[self.score[r][c] + 0.1 * (s_av[r][c] - self.score[r][c])
                               for c in range(n)] for r in range(n)]

    def _check_scenario(self, scen):
        if not isinstance(scen, dict):
            self.bad(f"scenario must be an object, got {type(scen).__name__}")
            return None
        ok = True
        kd = key_diff(scen, SCENARIO_KEYS)
        if kd:
            self.bad(f"scenario keys: {kd}")
            ok = False
        for k in SCENARIO_INT_KEYS:
            if k in scen and not is_int(scen[k]):
                self.bad(f"scenario.{k} must be an integer, got {scen[k]!r}")
                ok = False
        for k in SCENARIO_NUM_KEYS:
            if k in scen and not is_num(scen[k]):
                self.bad(f"scenario.{k} must be a number, got {scen[k]!r}")
                ok = False
        if not ok:
            return None
        if scen["grid"] < 1:
            self.bad(f"scenario.grid must be >= 1, got {scen['grid']}")
            ok = False
        for k in ("n_drones", "n_rangers", "n_attackers"):
            if scen[k] < 0:
                self.bad(f"scenario.{k} must be >= 0, got {scen[k]}")
                ok = False
        if scen["T"] < 1:
            self.bad(f"scenario.T must be >= 1, got {scen['T']}")
            ok = False
        for k in ("beta", "kappa"):
            if not 0.0 <= scen[k] <= 1.0:
                self.bad(f"scenario.{k} must be a probability in [0, 1], got {scen[k]}")
                ok = False
        n = scen.get("grid", 0)
        if ok and scen["n_drones"] + scen["n_rangers"] > n * n:
            self.bad("more defenders than cells: distinct defender cells are impossible")
            ok = False
        return dict(scen) if ok else None

    def _check_density(self, dens, n):
        if not isinstance(dens, list) or len(dens) != n:
            got = len(dens) if isinstance(dens, list) else type(dens).__name__
            self.bad(f"density must be a list of {n} rows, got {got}")
            return None
        ok = True
        for r, row in enumerate(dens):
            if not isinstance(row, list) or len(row) != n:
                got = len(row) if isinstance(row, list) else type(row).__name__
                self.bad(f"density row {r} must have {n} values, got {got}")
                ok = False
                continue
            for c, v in enumerate(row):
                if not is_num(v):
                    self.bad(f"density[{r}][{c}] must be a number, got {v!r}")
                    ok = False
                elif not 0.0 <= v <= 1.0:
                    self.bad(f"density[{r}][{c}] = {v} outside [0, 1]")
                    ok = False
        if not ok:
            return None
        mx = max(max(row) for row in dens)
        if mx != 1.0:
            self.bad(f"density is not max-normalised: max is {mx!r}, expected exactly 1.0")
        return [[float(v) for v in row] for row in dens]

    def _check_cell(self, v, what, n):
        if (not isinstance(v, list) or len(v) != 2 or not all(is_int(x) for x in v)):
            self.bad(f"{what} must be [row, col] integers, got {v!r}")
            return None
        if not in_grid(v, n):
            self.bad(f"{what} {fmt_cell(v)} is outside the {n}x{n} grid")
            return None
        return (v[0], v[1])

    def _check_allocation(self, alloc, scen):
        if not isinstance(alloc, dict):
            self.bad(f"allocation must be an object, got {type(alloc).__name__}")
            return None
        n = scen["grid"]
        drones = [f"drone_{i}" for i in range(scen["n_drones"])]
        rangers = [f"ranger_{i}" for i in range(scen["n_rangers"])]
        attackers = [f"attacker_{i}" for i in range(scen["n_attackers"])]
        ok = True
        kd = key_diff(alloc, set(drones + rangers + attackers))
        if kd:
            self.bad(f"allocation keys: {kd}")
            ok = False
        cells = {}
        for a in drones + rangers + attackers:
            if a in alloc:
                c = self._check_cell(alloc[a], f"allocation.{a}", n)
                if c is None:
                    ok = False
                else:
                    cells[a] = c
        if not ok:
            return None
        for group, label in ((drones + rangers, "defender"), (attackers, "attacker")):
            seen = {}
            for a in group:
                if cells[a] in seen:
                    self.bad(f"allocation: {label} cells must be distinct, {seen[cells[a]]} and "
                             f"{a} both at {fmt_cell(cells[a])}")
                    ok = False
                else:
                    seen[cells[a]] = a
        return cells if ok else None

    # -- step
    def _check_step_schema(self, obj, ep: _Episode) -> bool:
        ok = True
        # "missing" is optional: the agents whose action did not arrive on a degraded DDS step.
        kd = key_diff({k: v for k, v in obj.items() if k != "missing"}, STEP_KEYS)
        if kd:
            self.bad(f"step line keys: {kd}")
            ok = False
        if "missing" in obj:
            m = obj["missing"]
            if not isinstance(m, list) or not m or any(a not in ep.agents for a in m) or len(set(m)) != len(m):
                self.bad(f"missing must be a non-empty list of distinct agents, got {m!r}")
                ok = False
            else:
                # An agent without an action stays, with no comm (drone action 4*3+2).
                acts = obj.get("actions") if isinstance(obj.get("actions"), dict) else {}
                for a in m:
                    stay = 14 if a.startswith("drone_") else 4
                    # A fleeing attacker's recorded action is its flee move: not checked here.
                    if a in acts and acts[a] != stay and not a.startswith("attacker_"):
                        self.bad(f"{a} is missing but its action is {acts[a]!r}, not stay ({stay})")
                        ok = False
        if "episode" in obj and obj["episode"] != ep.number:
            self.bad(f"step says episode {obj['episode']!r} inside episode {ep.number}")
            ok = False
        t = obj.get("t")
        if not is_int(t):
            self.bad(f"step t must be an integer, got {t!r}")
            ok = False
        if "done" in obj and not isinstance(obj["done"], bool):
            self.bad(f"done must be a boolean, got {obj['done']!r}")
            ok = False

        def agent_map(field, want, check_value, label):
            nonlocal ok
            m = obj.get(field)
            if field not in obj:
                return
            if not isinstance(m, dict):
                self.bad(f"{field} must be an object, got {type(m).__name__}")
                ok = False
                return
            kd = key_diff(m, set(want))
            if kd:
                self.bad(f"{field} keys: {kd}")
                ok = False
            for a in want:
                if a in m and not check_value(a, m[a]):
                    self.bad(f"{field}.{a} must be {label(a)}, got {m[a]!r}")
                    ok = False

        agent_map("actions", ep.agents,
                  lambda a, v: is_int(v) and 0 <= v < (15 if a.startswith("drone_") else 5),
                  lambda a: "an integer in 0..14" if a.startswith("drone_") else
                  "an integer in 0..4")
        agent_map("positions", ep.agents,
                  lambda a, v: isinstance(v, list) and len(v) == 2 and all(is_int(x) for x in v),
                  lambda a: "[row, col] integers")
        agent_map("detected", ep.drones, lambda a, v: isinstance(v, bool), lambda a: "a boolean")
        agent_map("signal_seen", ep.attackers, lambda a, v: isinstance(v, bool),
                  lambda a: "a boolean")
        agent_map("status", ep.attackers, lambda a, v: v in STATUSES,
                  lambda a: "one of " + "/".join(STATUSES))
        agent_map("rewards", ["team"] + ep.defenders, lambda a, v: is_num(v),
                  lambda a: "a finite number")
        if ok:
            for a in ep.agents:
                p = obj["positions"][a]
                if not in_grid(p, ep.n):
                    self.bad(f"positions.{a} {fmt_cell(p)} is outside the {ep.n}x{ep.n} grid")
                    ok = False
        return ok

    def on_step(self, obj):
        ep = self.ep
        if ep is None:
            self.bad("step line outside an episode (no episode line before it)")
            return
        self.steps += 1
        ep.steps += 1
        if getattr(ep, "schema_only", False):
            return
        t_obj = obj.get("t")
        if is_int(t_obj) and t_obj != ep.next_t and not ep.lost:
            self.bad(f"step t = {t_obj}, expected t = {ep.next_t}")
        if ep.done_seen:
            self.bad(f"step after the step with done = true (episode {ep.number})")
        if is_int(t_obj) and t_obj >= ep.T:
            self.bad(f"step t = {t_obj} beyond the horizon: T = {ep.T}, the last step is "
                     f"t = {ep.T - 1}")
        t = ep.next_t
        ep.next_t = (t_obj if is_int(t_obj) else t) + 1
        schema_ok = self._check_step_schema(obj, ep)
        if obj.get("done") is True:
            ep.done_seen = True
        if not schema_ok or not ep.semantic:
            if ep.semantic:
                ep.semantic = False
                self.bad(f"further rule checks of episode {ep.number} skipped after this "
                         "schema error")
            return
        self._check_step_rules(obj, ep, t_obj)

    def _check_step_rules(self, obj, ep: _Episode, t: int):
        n, sc = ep.n, ep.scen
        acts, pos_raw = obj["actions"], obj["positions"]
        missing = obj.get("missing") or []
        pos = {a: (pos_raw[a][0], pos_raw[a][1]) for a in ep.agents}
        prev, s0 = ep.pos, dict(ep.status)
        detected, seen, s1 = obj["detected"], obj["signal_seen"], obj["status"]
        rewards = obj["rewards"]

        # ---- step 2: moves
        for d in ep.drones:
            mv = acts[d] // 3
            exp = apply_move(prev[d], mv, n)
            if pos[d] != exp:
                self.bad(f"{d} at {fmt_cell(prev[d])} with action {acts[d]} (move "
                         f"{MOVE_NAMES[mv]}) should be at {fmt_cell(exp)}, trace says "
                         f"{fmt_cell(pos[d])}")
        for r in ep.rangers:
            mv = acts[r]
            exp = apply_move(prev[r], mv, n)
            if pos[r] != exp:
                self.bad(f"{r} at {fmt_cell(prev[r])} with action {mv} ({MOVE_NAMES[mv]}) "
                         f"should be at {fmt_cell(exp)}, trace says {fmt_cell(pos[r])}")
        for a in ep.attackers:
            mv = acts[a]
            if s0[a] == "active":
                dr, dc = MOVES[mv]
                target = (prev[a][0] + dr, prev[a][1] + dc)
                if mv == 4 and a not in missing:
                    self.bad(f"active {a} at {fmt_cell(prev[a])} has action 4 (stay); an "
                             "active attacker always moves to a neighbour (unless its action "
                             "is missing: the world's stay)")
                elif not in_grid(target, n):
                    self.bad(f"active {a} at {fmt_cell(prev[a])} moves {MOVE_NAMES[mv]} off "
                             "the grid; an active attacker moves to an in-grid neighbour")
                exp = apply_move(prev[a], mv, n)
                if pos[a] != exp:
                    self.bad(f"{a} at {fmt_cell(prev[a])} with action {mv} "
                             f"({MOVE_NAMES[mv]}) should be at {fmt_cell(exp)}, trace says "
                             f"{fmt_cell(pos[a])}")
                elif mv != 4 and in_grid(target, n):
                    self._check_attacker_policy(ep, a, prev[a], target)
            elif s0[a] == "fleeing":
                want = flee_move(prev[a], n)
                exp = apply_move(prev[a], want, n)
                if mv != want:
                    self.bad(f"fleeing {a} at {fmt_cell(prev[a])} took action {mv} "
                             f"({MOVE_NAMES[mv]}); the flee move toward the nearest edge "
                             f"(ties up, down, left, right) is {want} ({MOVE_NAMES[want]})")
                if pos[a] != exp:
                    self.bad(f"fleeing {a} at {fmt_cell(prev[a])} should be at "
                             f"{fmt_cell(exp)} after its flee move, trace says "
                             f"{fmt_cell(pos[a])}")
            else:
                if mv != 4:
                    self.bad(f"{s0[a]} {a} has action {mv}, expected 4 (stay)")
                if pos[a] != prev[a]:
                    self.bad(f"{s0[a]} {a} moved from {fmt_cell(prev[a])} to "
                             f"{fmt_cell(pos[a])}; it must stay at its last cell")

        # ---- step 3: detection (of attackers present at the start of the step)
        present = [a for a in ep.attackers if s0[a] in PRESENT]
        for d in ep.drones:
            here = [a for a in present if pos[a] == pos[d]]
            if detected[d] and not here:
                self.bad(f"{d} detected = true at {fmt_cell(pos[d])} but no present attacker "
                         "is in its cell after the move")
            if here and not detected[d] and sc["beta"] == 0:
                self.bad(f"{d} detected = false although {here[0]} is in its cell "
                         f"{fmt_cell(pos[d])} and beta = 0")
            if detected[d] and sc["beta"] == 1:
                self.bad(f"{d} detected = true with beta = 1 (the detector never fires)")

        # ---- step 4: signals (to attackers active at the start of the step)
        signallers = [d for d in ep.drones if acts[d] % 3 == COMM_SIGNAL]
        for a in ep.attackers:
            eligible = s0[a] == "active" and any(pos[d] == pos[a] for d in signallers)
            if seen[a] and not eligible:
                why = (f"it was {s0[a]} at the start of the step" if s0[a] != "active"
                       else f"no signalling drone is in its cell {fmt_cell(pos[a])}")
                self.bad(f"{a} signal_seen = true but {why}")
            if eligible and not seen[a] and sc["kappa"] == 0:
                self.bad(f"{a} signal_seen = false although a signalling drone shares its "
                         f"cell {fmt_cell(pos[a])} and kappa = 0")
            if seen[a] and sc["kappa"] == 1:
                self.bad(f"{a} signal_seen = true with kappa = 1")

        # ---- steps 5 and 7: capture, fleeing, fled
        ranger_cells = {pos[r] for r in ep.rangers}
        for a in ep.attackers:
            before, after = s0[a], s1[a]
            if after not in LEGAL_NEXT[before]:
                self.bad(f"{a}: illegal status transition {before} -> {after}")
                continue
            if before in FINAL:
                continue
            if pos[a] in ranger_cells:
                exp, why = "captured", f"a ranger shares its cell {fmt_cell(pos[a])}"
            elif before == "active" and not seen[a]:
                exp, why = "active", "it was active, saw no signal and no ranger is in its cell"
            else:
                origin = "was fleeing" if before == "fleeing" else "saw a signal"
                if on_edge(pos[a], n):
                    exp, why = "fled", f"it {origin} and stands on the edge cell {fmt_cell(pos[a])}"
                else:
                    exp, why = "fleeing", (f"it {origin}, no ranger is in its cell and "
                                           f"{fmt_cell(pos[a])} is not an edge cell")
            if after != exp:
                self.bad(f"{a} status {after!r} after the step, expected {exp!r}: {why}")

        # ---- steps 5, 6 and 8: rewards (from the trace's own events)
        caps = sum(1 for a in ep.attackers if s0[a] in PRESENT and s1[a] == "captured")
        fled = sum(1 for a in ep.attackers if s0[a] in PRESENT and s1[a] == "fled")
        damage = sum(ep.density[pos[a][0]][pos[a][1]] for a in ep.attackers
                     if s1[a] == "active")
        team_exp = sc["r_capture"] * caps - sc["r_attack"] * damage
        team = rewards["team"]
        if not close(team, team_exp):
            n_act = sum(1 for a in ep.attackers if s1[a] == "active")
            self.bad(f"rewards.team = {team!r}, expected {team_exp!r} (r_capture * {caps} "
                     f"captures - r_attack * damage {damage!r} of {n_act} active attackers)")
        na = len(ep.attackers)
        lo, hi = -na * sc["r_attack"], na * sc["r_capture"]
        if not (lo - TOL <= team <= hi + TOL):
            self.bad(f"rewards.team = {team!r} outside [{lo}, {hi}]")
        comm_sum = 0.0
        for d in ep.drones:
            comm = acts[d] % 3
            if comm == COMM_NOOP:
                term = 0.0
            elif detected[d]:
                term = sc["r_comm_hit"]
            else:
                term = sc["r_comm_miss"]
            comm_sum += term
            if not close(rewards[d], team + term):
                self.bad(f"rewards.{d} = {rewards[d]!r}, expected team + comm term = "
                         f"{team!r} + {term!r} (comm {COMM_NAMES[comm]}, detected "
                         f"{str(detected[d]).lower()})")
        for r in ep.rangers:
            if not close(rewards[r], team):
                self.bad(f"rewards.{r} = {rewards[r]!r}, expected the team reward {team!r}")

        # ---- termination
        all_final = all(s1[a] in FINAL for a in ep.attackers)
        done_exp = t >= ep.T - 1 or all_final
        if obj["done"] != done_exp:
            if done_exp:
                why = ("t = T - 1 is the last step" if t == ep.T - 1
                       else "every attacker is captured or fled")
                self.bad(f"done = false at t = {t}, expected true: {why}")
            else:
                self.bad(f"done = true at t = {t} although t < T - 1 = {ep.T - 1} and not "
                         "every attacker is captured or fled")

        # ---- bookkeeping for the next step and the summary
        for a in ep.attackers:
            if s1[a] == "active":
                ep.visited[a].add(pos[a])
        ep.pos = pos
        ep.status = dict(s1)
        ep.captures += caps
        ep.fled += fled
        ep.utility += team + comm_sum

    def _check_attacker_policy(self, ep: _Episode, a, here, target):
        if not self.attacker_policy:
            return
        nbrs = neighbours(here, ep.n)
        fresh = [c for c in nbrs if c not in ep.visited[a]]
        cands = fresh if fresh else nbrs
        if target not in cands:
            self.bad(f"active {a} at {fmt_cell(here)} moved to {fmt_cell(target)}, which it "
                     f"already visited this episode, although unvisited neighbours exist: "
                     + ", ".join(fmt_cell(c) for c in fresh))
            return
        if self.score is None or not self.score_ok:
            return
        best = max(self.score[c[0]][c[1]] for c in cands)
        got = self.score[target[0]][target[1]]
        if got < best - TOL:
            top = [c for c in cands if self.score[c[0]][c[1]] >= best - TOL]
            self.bad(f"active {a} at {fmt_cell(here)} moved to {fmt_cell(target)} with score "
                     f"{got:.12g}, but {', '.join(fmt_cell(c) for c in top)} has the highest "
                     f"score {best:.12g} among its candidate neighbours (contract attacker "
                     "behaviour)")

    # -- summary
    def on_summary(self, obj):
        ep = self.ep
        if ep is None:
            self.bad("summary line outside an episode (no episode line before it)")
            return
        self.ep = None
        kd = key_diff(obj, SUMMARY_KEYS)
        if kd:
            self.bad(f"summary line keys: {kd}")
        if "episode" in obj and obj["episode"] != ep.number:
            self.bad(f"summary says episode {obj['episode']!r} for episode {ep.number}")
        for k in ("steps", "captures", "fled"):
            if k in obj and (not is_int(obj[k]) or obj[k] < 0):
                self.bad(f"summary.{k} must be a non-negative integer, got {obj[k]!r}")
        if "defender_utility" in obj and not is_num(obj["defender_utility"]):
            self.bad(f"summary.defender_utility must be a number, got "
                     f"{obj['defender_utility']!r}")
        if getattr(ep, "schema_only", False):
            return
        if not ep.done_seen and not ep.lost:
            self.bad(f"episode {ep.number} ends without a step with done = true")
        if is_int(obj.get("steps")) and obj["steps"] != ep.steps and not ep.lost:
            self.bad(f"summary.steps = {obj['steps']}, but episode {ep.number} has "
                     f"{ep.steps} step lines")
        if not ep.semantic:
            return
        if is_int(obj.get("captures")) and obj["captures"] != ep.captures:
            self.bad(f"summary.captures = {obj['captures']}, but {ep.captures} captures "
                     "happened in the steps")
        if is_int(obj.get("fled")) and obj["fled"] != ep.fled:
            self.bad(f"summary.fled = {obj['fled']}, but {ep.fled} attackers fled in the steps")
        u = obj.get("defender_utility")
        if is_num(u) and not close(u, ep.utility):
            self.bad(f"summary.defender_utility = {u!r}, but the sum of team rewards and comm "
                     f"terms is {ep.utility!r}")


# ----------------------------------------------------------------------------- API and CLI

def check_lines_stats(lines: list[str], attacker_policy: bool = True):
    """Check one trace (a list of lines). Returns (violations, episodes, steps)."""
    ch = Checker(attacker_policy=attacker_policy)
    for i, text in enumerate(lines, start=1):
        ch.feed(i, text.rstrip("\r\n"))
    ch.finish()
    return ch.violations, ch.episodes, ch.steps


def check_lines(lines: list[str]) -> list[str]:
    """Violations (``line N: message``) found in one trace given as a list of lines."""
    return check_lines_stats(lines)[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Check gsg JSON Lines traces against the contract (docs/contract.md §1).")
    ap.add_argument("files", nargs="+", metavar="TRACE.jsonl")
    ap.add_argument("--quiet", action="store_true",
                    help="print only the one-line summary (no per-violation lines)")
    ap.add_argument("--limit", type=int, default=200,
                    help="print at most this many violations per file (default 200; 0 = all)")
    ap.add_argument("--no-attacker-policy", action="store_true",
                    help="skip the extra check of the attacker's move choice")
    args = ap.parse_args(argv)
    total_eps = total_steps = total_bad = 0
    for path in args.files:
        try:
            with open(path, encoding="utf-8") as f:
                lines = f.read().splitlines()
        except (OSError, UnicodeDecodeError) as e:
            print(f"{path}: cannot read: {e}", file=sys.stderr)
            total_bad += 1
            continue
        viol, eps, steps = check_lines_stats(lines, not args.no_attacker_policy)
        total_eps += eps
        total_steps += steps
        total_bad += len(viol)
        if not args.quiet:
            shown = viol if args.limit <= 0 else viol[:args.limit]
            for v in shown:
                print(f"{path}:{v[len('line '):]}" if v.startswith("line ") else f"{path}: {v}")
            if len(shown) < len(viol):
                print(f"{path}: ... and {len(viol) - len(shown)} more violations")
    files = f"{len(args.files)} file{'s' if len(args.files) != 1 else ''}"
    if total_bad:
        print(f"FAIL: {total_bad} violation{'s' if total_bad != 1 else ''} in {files} "
              f"({total_eps} episodes, {total_steps} steps)")
        return 1
    print(f"ok: {total_eps} episodes, {total_steps} steps checked ({files})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
