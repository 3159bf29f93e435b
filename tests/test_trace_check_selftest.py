"""Self-test of tests/trace_check.py: a hand-made valid trace must pass, corrupted ones must fail.

Run from the repository root:  python3 -m unittest tests/test_trace_check_selftest.py
Standard library only.

The valid trace is a 5x5 park with one drone, one ranger and one attacker, T = 4, beta = kappa = 0
(so detections and signals are certain), rewards 5 / 1 / 0.1 / -0.1, density
d(r, c) = (5 r + c + 1) / 25 rounded to 2 places (0.04 at the top-left, 1.0 at the bottom-right).
Every value was worked out by hand from the contract, docs/contract.md §1:

episode 0 -- signal, flee (tie broken "down" before "right"), capture beats fleeing out:
  allocation drone (2,3), ranger (4,4), attacker (2,3) (an attacker may share a defender's cell).
  Attacker neighbours (1,3) (3,3) (2,2) (2,4) are all at distance 1 from a defender, so their
  distance ranks tie and density decides: (3,3) with 0.76.
  t0: drone down + signal (3) -> (3,3); attacker down -> (3,3): detected, signal seen, fleeing
      (not an edge). No damage (a deterred attacker does none). team 0, drone +0.1.
  t1: fleeing attacker at (3,3): edges up 3, down 1, left 3, right 1 -> "down" -> (4,3), an edge;
      ranger moves left onto (4,3) -> captured (step 5 before step 7). team +5. done (all gone).
episode 1 -- an active attacker for the whole horizon, notify hit / miss, an off-grid stay:
  allocation drone (3,2), ranger (4,4), attacker (4,3); its greedy path under the persistent
  score map (0.9 * s_av(ep 0) + 0.1 * s_av(ep 1)) is (4,2) (4,1) (4,0) (3,0).
  t0: drone down + notify (4) onto (4,2) with the attacker: hit. ranger up -> (3,4).
  t1: drone stay + notify (13), attacker gone to (4,1): miss. t2: drone left + no-op (8).
  t3: drone up + no-op (2); ranger right (3) off the grid: stays at (3,4). done at t = T - 1.
  damage 0.92, 0.88, 0.84, 0.64.
episode 2 -- signal on an edge: fled in the same step:
  allocation drone (4,1), ranger (4,4), attacker (3,0); attacker goes down to the edge (4,0), the
  drone moves left + signal (6) onto it -> fled. team 0, drone +0.1, done.
"""

from __future__ import annotations

import copy
import io
import json
import os
import sys
import tempfile
import unittest
from contextlib import redirect_stdout

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import trace_check  # noqa: E402

N = 5
DENSITY = [[round((r * N + c + 1) / 25, 2) for c in range(N)] for r in range(N)]
SCENARIO = {"grid": 5, "n_drones": 1, "n_rangers": 1, "n_attackers": 1, "T": 4,
            "beta": 0.0, "kappa": 0.0, "r_capture": 5.0, "r_attack": 1.0,
            "r_comm_hit": 0.1, "r_comm_miss": -0.1}
HIT, MISS = 0.1, -0.1


def episode(e, drone, ranger, attacker):
    return {"type": "episode", "episode": e, "scenario": dict(SCENARIO),
            "density": copy.deepcopy(DENSITY),
            "allocation": {"drone_0": drone, "ranger_0": ranger, "attacker_0": attacker}}


def step(e, t, acts, pos, detected, seen, status, team, comm, done):
    da, ra, aa = acts
    return {"type": "step", "episode": e, "t": t,
            "actions": {"drone_0": da, "ranger_0": ra, "attacker_0": aa},
            "positions": {"drone_0": pos[0], "ranger_0": pos[1], "attacker_0": pos[2]},
            "detected": {"drone_0": detected},
            "signal_seen": {"attacker_0": seen},
            "status": {"attacker_0": status},
            "rewards": {"team": team, "drone_0": team + comm, "ranger_0": team},
            "done": done}


def summary(e, steps, utility, captures, fled):
    return {"type": "summary", "episode": e, "steps": steps, "defender_utility": utility,
            "captures": captures, "fled": fled}


def valid_records():
    return [
        # line 1..4: episode 0
        episode(0, [2, 3], [4, 4], [2, 3]),
        step(0, 0, (3, 4, 1), ([3, 3], [4, 4], [3, 3]), True, True, "fleeing", 0.0, HIT, False),
        step(0, 1, (14, 2, 1), ([3, 3], [4, 3], [4, 3]), False, False, "captured", 5.0, 0.0,
             True),
        summary(0, 2, 0.0 + HIT + 5.0, 1, 0),
        # line 5..10: episode 1
        episode(1, [3, 2], [4, 4], [4, 3]),
        step(1, 0, (4, 0, 2), ([4, 2], [3, 4], [4, 2]), True, False, "active", -0.92, HIT,
             False),
        step(1, 1, (13, 4, 2), ([4, 2], [3, 4], [4, 1]), False, False, "active", -0.88, MISS,
             False),
        step(1, 2, (8, 4, 2), ([4, 1], [3, 4], [4, 0]), False, False, "active", -0.84, 0.0,
             False),
        step(1, 3, (2, 3, 0), ([3, 1], [3, 4], [3, 0]), False, False, "active", -0.64, 0.0,
             True),
        summary(1, 4, -0.92 + HIT - 0.88 + MISS - 0.84 - 0.64, 0, 0),
        # line 11..13: episode 2
        episode(2, [4, 1], [4, 4], [3, 0]),
        step(2, 0, (6, 0, 1), ([4, 0], [3, 4], [4, 0]), True, True, "fled", 0.0, HIT, True),
        summary(2, 1, HIT, 0, 1),
    ]


def to_lines(records):
    return [json.dumps(r) for r in records]


class TraceCheckSelfTest(unittest.TestCase):
    def assert_rejected(self, records, line, needle, lines=None):
        viol = trace_check.check_lines(lines if lines is not None else to_lines(records))
        self.assertTrue(viol, "the checker accepted a corrupted trace")
        hits = [v for v in viol if v.startswith(f"line {line}:") and needle in v]
        self.assertTrue(hits, f"expected a violation on line {line} mentioning {needle!r}, got:\n"
                        + "\n".join(viol))
        return viol

    # ---------------------------------------------------------------- the valid trace
    def test_valid_trace_accepted(self):
        viol = trace_check.check_lines(to_lines(valid_records()))
        self.assertEqual(viol, [], "\n".join(viol))

    def test_cli_ok_and_fail(self):
        with tempfile.TemporaryDirectory() as d:
            good = os.path.join(d, "good.jsonl")
            bad = os.path.join(d, "bad.jsonl")
            with open(good, "w") as f:
                f.write("\n".join(to_lines(valid_records())) + "\n")
            recs = valid_records()
            recs[5]["rewards"]["ranger_0"] = 1.0
            with open(bad, "w") as f:
                f.write("\n".join(to_lines(recs)) + "\n")
            out = io.StringIO()
            with redirect_stdout(out):
                rc = trace_check.main([good])
            self.assertEqual(rc, 0)
            self.assertIn("ok: 3 episodes, 7 steps checked", out.getvalue())
            out = io.StringIO()
            with redirect_stdout(out):
                rc = trace_check.main([bad])
            self.assertEqual(rc, 1)
            self.assertIn("bad.jsonl:6:", out.getvalue())
            out = io.StringIO()
            with redirect_stdout(out):
                rc = trace_check.main(["--quiet", bad])
            self.assertEqual(rc, 1)
            self.assertEqual(len(out.getvalue().strip().splitlines()), 1)

    # ---------------------------------------------------------------- corrupted variants
    def test_wrong_team_reward(self):
        recs = valid_records()
        st = recs[5]  # episode 1, t0: damage 0.92 at (4,2)
        for k in st["rewards"]:
            st["rewards"][k] += 0.02
        recs[9]["defender_utility"] += 0.02
        self.assert_rejected(recs, 6, "rewards.team")

    def test_damage_by_newly_fleeing_attacker(self):
        recs = valid_records()
        st = recs[1]  # the attacker started fleeing at t0: it does no damage
        for k in st["rewards"]:
            st["rewards"][k] -= DENSITY[3][3]
        recs[3]["defender_utility"] -= DENSITY[3][3]
        self.assert_rejected(recs, 2, "rewards.team")

    def test_wrong_drone_comm_reward(self):
        recs = valid_records()
        recs[6]["rewards"]["drone_0"] = recs[6]["rewards"]["team"] + HIT  # a miss paid as a hit
        self.assert_rejected(recs, 7, "rewards.drone_0")

    def test_wrong_ranger_reward(self):
        recs = valid_records()
        recs[6]["rewards"]["ranger_0"] = recs[6]["rewards"]["drone_0"]
        self.assert_rejected(recs, 7, "rewards.ranger_0")

    def test_illegal_ranger_move(self):
        recs = valid_records()
        recs[5]["positions"]["ranger_0"] = [2, 4]  # teleport two cells up
        self.assert_rejected(recs, 6, "ranger_0")

    def test_off_grid_move_is_a_stay(self):
        recs = valid_records()
        recs[8]["positions"]["ranger_0"] = [3, 5]
        self.assert_rejected(recs, 9, "outside")

    def test_drone_move_ignores_comm_part(self):
        recs = valid_records()
        recs[5]["actions"]["drone_0"] = 1  # move up + notify instead of down + notify
        self.assert_rejected(recs, 6, "drone_0")

    def test_active_attacker_stays(self):
        recs = valid_records()
        st = recs[8]
        st["actions"]["attacker_0"] = 4
        st["positions"]["attacker_0"] = [4, 0]
        st["rewards"] = {"team": -0.84, "drone_0": -0.84, "ranger_0": -0.84}
        self.assert_rejected(recs, 9, "always moves")

    def test_missing_key(self):
        recs = valid_records()
        del recs[6]["signal_seen"]
        self.assert_rejected(recs, 7, "missing signal_seen")

    def test_extra_key_and_wrong_agent_ids(self):
        recs = valid_records()
        recs[6]["extra"] = 1
        self.assert_rejected(recs, 7, "extra extra")
        recs = valid_records()
        recs[6]["detected"] = {"drone_1": False}
        self.assert_rejected(recs, 7, "detected keys")

    def test_bad_density(self):
        recs = valid_records()
        recs[4]["density"][4][4] = 0.99  # no longer max-normalised
        self.assert_rejected(recs, 5, "max-normalised")
        recs = valid_records()
        recs[4]["density"].pop()
        self.assert_rejected(recs, 5, "density")

    def test_bad_allocation(self):
        recs = valid_records()
        recs[4]["allocation"]["ranger_0"] = [3, 2]  # on the drone's cell
        self.assert_rejected(recs, 5, "distinct")

    def test_capture_not_flagged(self):
        recs = valid_records()
        st = recs[2]  # the ranger steps onto the fleeing attacker's edge cell: captured, not fled
        st["status"]["attacker_0"] = "fled"
        st["rewards"] = {"team": 0.0, "drone_0": 0.0, "ranger_0": 0.0}
        recs[3].update(defender_utility=HIT, captures=0, fled=1)
        self.assert_rejected(recs, 3, "expected 'captured'")

    def test_capture_without_ranger(self):
        recs = valid_records()
        st = recs[6]
        st["status"]["attacker_0"] = "captured"
        st["rewards"] = {"team": 5.0, "drone_0": 4.9, "ranger_0": 5.0}
        st["done"] = True
        self.assert_rejected(recs, 7, "expected 'active'")

    def test_wrong_flee_direction(self):
        recs = valid_records()
        st = recs[2]  # down and right tie; down comes first
        st["actions"]["attacker_0"] = 3
        st["positions"]["attacker_0"] = [3, 4]
        self.assert_rejected(recs, 3, "flee move")

    def test_signal_not_seen_at_kappa_zero(self):
        recs = valid_records()
        st = recs[11]
        st["signal_seen"]["attacker_0"] = False
        st["status"]["attacker_0"] = "active"
        self.assert_rejected(recs, 12, "kappa = 0")

    def test_signal_seen_without_signal(self):
        recs = valid_records()
        recs[5]["signal_seen"]["attacker_0"] = True  # drone 0 notified, it did not signal
        self.assert_rejected(recs, 6, "signal_seen = true")

    def test_edge_signal_not_fled(self):
        recs = valid_records()
        st = recs[11]
        st["status"]["attacker_0"] = "fleeing"
        st["done"] = False
        self.assert_rejected(recs, 12, "expected 'fled'")

    def test_detection_missed_at_beta_zero(self):
        recs = valid_records()
        st = recs[5]
        st["detected"]["drone_0"] = False
        st["rewards"]["drone_0"] = st["rewards"]["team"] + MISS
        self.assert_rejected(recs, 6, "beta = 0")

    def test_phantom_detection(self):
        recs = valid_records()
        recs[7]["detected"]["drone_0"] = True
        self.assert_rejected(recs, 8, "no present attacker")

    def test_done_missing_at_the_end(self):
        recs = valid_records()
        recs[8]["done"] = False  # t = T - 1
        self.assert_rejected(recs, 9, "done = false")
        recs = valid_records()
        recs[2]["done"] = False  # everyone captured or fled
        self.assert_rejected(recs, 3, "done = false")

    def test_done_too_early(self):
        recs = valid_records()
        recs[6]["done"] = True
        self.assert_rejected(recs, 7, "done = true")

    def test_step_beyond_T(self):
        recs = valid_records()
        extra = copy.deepcopy(recs[8])
        extra["t"] = 4
        recs[8]["done"] = False
        recs.insert(9, extra)
        recs[10]["steps"] = 5
        self.assert_rejected(recs, 10, "beyond the horizon")

    def test_bad_t_sequence(self):
        recs = valid_records()
        recs[7]["t"] = 5
        self.assert_rejected(recs, 8, "expected t = 2")

    def test_summary_mismatch(self):
        recs = valid_records()
        recs[9]["defender_utility"] += 0.1
        self.assert_rejected(recs, 10, "defender_utility")
        recs = valid_records()
        recs[3]["captures"] = 0
        self.assert_rejected(recs, 4, "summary.captures")
        recs = valid_records()
        recs[12]["steps"] = 2
        self.assert_rejected(recs, 13, "summary.steps")

    def test_missing_summary_and_bad_json(self):
        recs = valid_records()
        del recs[12]
        self.assert_rejected(recs, 12, "no summary")
        lines = to_lines(valid_records())
        lines[6] = lines[6][:-1]
        self.assert_rejected(None, 7, "not valid JSON", lines=lines)

    def test_attacker_revisits_a_cell(self):
        recs = valid_records()
        st = recs[8]  # at (4,0) the unvisited neighbour is (3,0); (4,1) was visited at t1
        st["actions"]["attacker_0"] = 3
        st["positions"]["attacker_0"] = [4, 1]
        self.assert_rejected(recs, 9, "already visited")

    def test_attacker_ignores_score(self):
        recs = valid_records()
        st = recs[7]  # at (4,1) the best unvisited neighbour is (4,0), not (3,1)
        st["actions"]["attacker_0"] = 0
        st["positions"]["attacker_0"] = [3, 1]
        st["rewards"] = {"team": -0.68, "drone_0": -0.68, "ranger_0": -0.68}
        self.assert_rejected(recs, 8, "highest score")


if __name__ == "__main__":
    unittest.main()
