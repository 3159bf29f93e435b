# Drone -> attackers and defenders, on /gsg/drones/signal: a drone signalled in step t.

std_msgs/Header header  # stamp: the simulation time of step t
uint64 episode          # episode index within the run
uint32 t                # the step in which the drone signalled
string drone_id         # the signalling drone: drone_<i>
Cell cell               # the cell the drone signalled from
