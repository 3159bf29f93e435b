# World -> one agent, on /gsg/<agent_id>/sensor: what that agent senses before it acts for step t.
# The world publishes one per agent per step; the agent answers with one gsg_msgs/Action for the
# same (episode, t), unless done is true.

std_msgs/Header header  # stamp: the simulation time of step t; frame_id: "park"
uint64 seed             # the run seed (the same for every episode of a run)
uint64 episode          # episode index within the run, from 0
uint32 t                # the step the agent must now act for, from 0
string agent_id         # the addressee: drone_<i>, ranger_<i> or attacker_<i>
Cell position           # the agent's own cell now
bool detected           # drones: the drone's own detector fired in the last step; false for others

# Attacker status (attackers only; 0 for defenders).
uint8 STATUS_ACTIVE=0   # still in the park, not yet fleeing
uint8 STATUS_FLEEING=1  # heading for the boundary after a signal
uint8 STATUS_CAPTURED=2 # caught by a ranger
uint8 STATUS_FLED=3     # left the park
uint8 status            # one of the STATUS_* constants

Cell[] defender_allocation  # attackers at t = 0: every defender's allocation cell, drones then rangers; empty otherwise
bool episode_start          # true on the first sensor message of an episode (t = 0)
bool done                   # the episode is over; no action is expected for this message
