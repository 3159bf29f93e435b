# Drone -> rangers and drones, on /gsg/drones/notify: a drone notified in step t. Attackers never
# subscribe to this topic.

std_msgs/Header header  # stamp: the simulation time of step t
uint64 episode          # episode index within the run
uint32 t                # the step in which the drone notified
string drone_id         # the notifying drone: drone_<i>
Cell cell               # the cell the drone notified from
