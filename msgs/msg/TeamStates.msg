# Team relay -> defenders, on /gsg/team/states (`gsg launch --team relay` only): the team states of
# step t the relay `/gsg/team_relay` has heard on /gsg/team/state, one sample for the whole team
# instead of one per teammate. Published once every defender it waits for has been heard (or at
# its timeout with those heard so far), and again when a state of the step arrives later or is
# repeated. Attackers never subscribe to this topic.

std_msgs/Header header  # stamp: the simulation time of step t
uint64 episode          # episode index within the run
uint32 t                # the step these states belong to
TeamState[] states      # the states heard, in defender order (drones, then rangers); at most one each
