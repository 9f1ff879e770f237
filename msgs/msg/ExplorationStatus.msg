# Per-step progress of an exploration episode, published by the mapper/evaluator.

# Value of last_action before the first action of an episode.
uint8 NO_ACTION=255

std_msgs/Header header        # stamp = simulation time of this step; frame_id = map frame
uint32 episode                # episode index, counting from 0
uint32 step                   # steps taken in this episode (0 = initial frame)
float32 explored_free_area_m2 # mapped-as-free area that is truly free (m^2)
float32 falsely_free_area_m2  # mapped-as-free area that is actually occupied/outside (m^2)
float32 score_m2              # the paper's score: explored_free_area_m2 - falsely_free_area_m2 (m^2)
uint32 collisions             # refused moves (bumps) so far in this episode
uint8 last_action             # last executed action, 0..5 = actions.Action; NO_ACTION = none yet
