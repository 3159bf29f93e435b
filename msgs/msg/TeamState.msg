# Defender -> defenders, on /gsg/team/state: one defender's shared state for step t, published
# after it got its sensor message for t and before it acts.

std_msgs/Header header  # stamp: the simulation time of step t
uint64 episode          # episode index within the run
uint32 t                # the step this state belongs to
string agent_id         # the sender: drone_<i> or ranger_<i>
Cell position           # the sender's cell now
bool detected           # drones: the sender's detector fired in the last step; false for rangers

# The communication the sender made in the last step (drones; rangers always COMM_NONE).
uint8 COMM_SIGNAL=0     # signalled (attackers nearby are scared off)
uint8 COMM_NOTIFY=1     # notified the rangers and drones
uint8 COMM_NONE=2       # no communication
uint8 last_comm         # one of the COMM_* constants
