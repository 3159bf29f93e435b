# World -> anyone, on /gsg/deployment (transient local, keep last 1): the deployment in force for
# an episode, as the allocator served it to the world (both sides), published at the episode's
# start, so a dashboard or a node that joins late sees where every agent started.

std_msgs/Header header  # stamp: the simulation time of the episode's first step
uint64 episode          # episode index within the run
uint64 seed             # the run seed
string source           # where the cells came from (the allocator's answer message)
string[] agent_ids      # drones, rangers, then attackers (agent ids)
Cell[] cells            # cells[i] is agent_ids[i]'s start cell
