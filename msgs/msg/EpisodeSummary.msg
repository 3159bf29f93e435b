# World -> anyone, on /gsg/episode/summary: one message when an episode ends.

std_msgs/Header header    # stamp: the simulation time at the end of the episode
uint64 episode            # episode index within the run
uint32 steps              # steps played
float64 defender_utility  # the defenders' utility of the episode
uint32 captures           # attackers captured
uint32 fled               # attackers that fled
float64 damage            # damage the attackers did to the park
uint32 missing_actions    # actions that timed out in the episode
uint32 rejected_messages  # messages the world rejected in the episode
