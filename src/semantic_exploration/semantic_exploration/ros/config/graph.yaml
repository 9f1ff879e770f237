# Parameters of the whole exploration graph, read by every node (`--params-file`), as `ros2 launch`
# would pass them. Any `<section>.<field>` of the preset can be set here, e.g. `camera.width: 128`.
/**:
  ros__parameters:
    preset: lite
    seed: 0
    device: cpu
    checkpoint: shipped   # the trained model shipped for the preset; "none" = untrained, or a .pt path
sim_node:
  ros__parameters:
    split: test
    building_pool: 1
    start_kind: any
    episodes: 1
    rate_hz: 0.0
policy_node:
  ros__parameters:
    greedy: false
base_node:  # only with explore-launch --base continuous (or on a robot)
  ros__parameters:
    episodes: 1
