# World -> dashboards and the recorder, on /gsg/world/state: the ground truth after a step.
# Agents never read this topic. Arrays are indexed by agent number (drone_0, drone_1, ...).

std_msgs/Header header    # stamp: the simulation time after the step
uint64 episode            # episode index within the run
uint32 t                  # steps done so far in this episode
Cell[] drones             # every drone's cell
Cell[] rangers            # every ranger's cell
Cell[] attackers          # every attacker's cell
uint8[] attacker_status   # every attacker's status (AgentSensor STATUS_*)
bool[] drone_detected     # every drone's detector result in the last step
uint8[] drone_comm        # every drone's communication in the last step (TeamState COMM_*)
bool[] signal_seen        # every attacker: saw a drone's signal in the last step
float64 team_reward       # the defenders' team reward of the last step
float64 defender_utility  # the defenders' utility so far in this episode
uint32 captures           # attackers captured so far
uint32 fled               # attackers that have fled so far
bool done                 # the episode is over
uint32 missing_actions    # actions that timed out so far this episode (the agent stayed, no comm)
uint32 rejected_messages  # messages the world rejected so far this episode (wrong episode, step or sender)
