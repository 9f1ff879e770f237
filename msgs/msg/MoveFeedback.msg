# What the robot base reports after executing a command (the "bump signal").

# Value of action on the first frame of an episode (no command executed yet).
uint8 NO_ACTION=255

std_msgs/Header header        # stamp = time the move finished; frame_id = odom frame
uint32 episode                # episode index, counting from 0
uint32 step                   # steps taken in this episode after this move (0 = initial frame)
uint8 action                  # executed action, 0..5 = actions.Action; NO_ACTION on an episode's first frame
bool collided                 # the move was refused (bump); the pose is unchanged
bool episode_start            # this frame starts a new episode: maps must be reset
bool episode_end              # the episode's last frame: it is mapped and scored, no action follows it
