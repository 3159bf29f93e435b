# Agent -> world, on /gsg/<agent_id>/action: the agent's action for step t of an episode.

std_msgs/Header header  # stamp: the simulation time of step t (copied from the sensor message)
uint64 episode          # episode index, copied from the sensor message
uint32 t                # the step this action is for, copied from the sensor message
string agent_id         # the sender: drone_<i>, ranger_<i> or attacker_<i>
# move: 0 up, 1 down, 2 left, 3 right, 4 stay; comm: 0 signal, 1 notify, 2 none (TeamState COMM_*).
uint8 action            # drones 0..14 = move * 3 + comm; rangers and attackers 0..4 = move
